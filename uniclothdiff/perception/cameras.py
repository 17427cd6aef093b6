"""Pinhole depth cameras: intrinsics presets, look-at poses, randomised rigs, calibration error.

Poses are world_from_camera (4, 4) matrices in the OpenCV convention: camera +z looks
forward, +x points right in the image and +y down. Pixel (u, v) has its centre at image
coordinates (u, v), so column u looks along ((u - cx) / fx, (v - cy) / fy, 1).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from . import exact

# Approximate depth-stream intrinsics of the two sensors on the paper's real robots.
_PRESETS = {
    "d435": (640, 480, 615.0, 615.0, 320.0, 240.0),
    "l515": (1024, 768, 735.0, 735.0, 512.0, 384.0),
}


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one depth image (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def as_array(self) -> np.ndarray:
        """The intrinsics as float64 [width, height, fx, fy, cx, cy]."""
        return np.array([self.width, self.height, self.fx, self.fy, self.cx, self.cy], dtype=np.float64)

    @staticmethod
    def from_array(a) -> "Intrinsics":
        """Inverse of as_array."""
        w, h, fx, fy, cx, cy = np.asarray(a, dtype=np.float64).reshape(6)
        return Intrinsics(int(round(w)), int(round(h)), float(fx), float(fy), float(cx), float(cy))

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def preset(name: str, scale: float = 1.0) -> Intrinsics:
    """Intrinsics of a named sensor ('d435', 'l515'), resolution and focal lengths times scale."""
    key = name.lower()
    if key not in _PRESETS:
        raise ValueError(f"unknown camera preset {name!r}; allowed: {sorted(_PRESETS)}")
    if not scale > 0:
        raise ValueError(f"scale must be > 0, got {scale}")
    w, h, fx, fy, cx, cy = _PRESETS[key]
    # Scaling everything together keeps the field of view, so a cheap render sees the same scene.
    return Intrinsics(max(1, int(round(w * scale))), max(1, int(round(h * scale))),
                      fx * scale, fy * scale, cx * scale, cy * scale)


@lru_cache(maxsize=8)
def _pixel_directions(intrinsics: Intrinsics, dtype: str) -> np.ndarray:
    u = (np.arange(intrinsics.width, dtype=np.float64) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height, dtype=np.float64) - intrinsics.cy) / intrinsics.fy
    d = np.empty((intrinsics.height, intrinsics.width, 3), dtype=dtype)
    d[..., 0], d[..., 1], d[..., 2] = u[None, :], v[:, None], 1.0
    d.setflags(write=False)  # cached and shared between calls
    return d


def pixel_directions(intrinsics: Intrinsics, dtype: str = "float64") -> np.ndarray:
    """Camera-frame ray direction of every pixel, (H, W, 3) with z = 1 (read-only, cached)."""
    return _pixel_directions(intrinsics, np.dtype(dtype).name)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """world_from_camera (4, 4) of a camera at eye looking at target, OpenCV axes (+y down)."""
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    f = target - eye
    dist = exact.norm(f)
    if dist < 1e-12:
        raise ValueError("eye and target coincide")
    f /= dist
    up = np.asarray(up, dtype=np.float64)
    right = np.cross(f, up)
    if exact.norm(right) < 1e-6 * max(exact.norm(up), 1e-12):
        # Looking along up: any perpendicular works; the world axis least aligned with f keeps it stable.
        right = np.cross(f, np.eye(3)[np.argmin(np.abs(f))])
    right /= exact.norm(right)
    down = np.cross(f, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, down, f, eye
    return T


def sample_camera_poses(rng: np.random.Generator, n: int, target, distance_m=(0.6, 1.0),
                        elevation_deg=(35.0, 80.0), azimuth_deg=(0.0, 360.0),
                        target_jitter_m: float = 0.02) -> np.ndarray:
    """n random world_from_camera poses on a sphere around target, azimuths stratified, (n, 4, 4)."""
    target = np.asarray(target, dtype=np.float64)
    # One azimuth per equal sector so that a multi-camera rig surrounds the cloth, as a real one would.
    a0, a1 = azimuth_deg
    az = np.radians(a0 + (np.arange(n) + rng.random(n)) * (a1 - a0) / n)
    el = np.radians(rng.uniform(*elevation_deg, size=n))
    dist = rng.uniform(*distance_m, size=n)
    # Aim points uniform in a ball: real rigs are never aimed exactly at the cloth centre.
    g = rng.standard_normal((n, 3))
    g *= (target_jitter_m * rng.random(n) ** (1 / 3) / np.maximum(np.linalg.norm(g, axis=1), 1e-12))[:, None]
    aims = target + g
    eyes = aims + dist[:, None] * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    return np.stack([look_at(e, t) for e, t in zip(eyes, aims)]) if n else np.zeros((0, 4, 4))


def perturb_extrinsics(rng: np.random.Generator, world_from_camera, rotation_deg: float = 1.5,
                       translation_m: float = 0.005) -> np.ndarray:
    """A calibration error: the pose rotated about its centre and shifted by bounded random amounts."""
    T = np.array(world_from_camera, dtype=np.float64)
    axis = rng.standard_normal(3)
    axis /= max(exact.norm(axis), 1e-12)
    angle = np.radians(rng.uniform(-rotation_deg, rotation_deg))
    # Left-multiplying only the rotation keeps the camera centre in place; its error is the translation term.
    T[:3, :3] = exact.matmul(Rotation.from_rotvec(axis * angle).as_matrix(), T[:3, :3])
    T[:3, 3] += rng.uniform(-translation_m, translation_m, size=3)
    return T


def pose_error(a, b) -> tuple[float, float]:
    """Rotation angle (deg) and camera-centre distance (m) between two world_from_camera poses."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    # Via a rotation vector rather than arccos of the trace, which loses precision at small angles.
    angle = Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).magnitude()
    return float(np.degrees(angle)), float(np.linalg.norm(a[:3, 3] - b[:3, 3]))


def camera_from_world(world_from_camera) -> np.ndarray:
    """Inverse of a rigid world_from_camera pose."""
    T = np.asarray(world_from_camera, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv
