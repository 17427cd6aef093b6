"""Scale + ICP: fit a mesh estimate onto the observed (segmented, possibly partial) point cloud.

The DPM predicts template-ordered vertices in the frame of the cloud; on real data its scale and
placement can be off by a little. As in the usual estimate-then-register pipeline:

1. scale: the ratio of the RMS radii of the cloud and of the vertices that are seen (nearest cloud
   point within `max_distance_m`; hidden ones would bias it), clamped to `scale_range`, applied about
   the vertices' centroid;
2. rigid ICP (open3d, point-to-point) from the scaled vertices to the cloud; correspondences beyond
   `max_distance_m` are ignored, so hidden parts do not pull; a rotation above `max_rotation_deg` is
   refused (the mesh is then only scaled);
3. the result is kept only if the mean distance from the cloud's points to their nearest vertex does
   not grow (one-sided: hidden vertices have no points, so a distance over vertices would reward
   pulling the mesh into the seen part); otherwise the estimate is returned unchanged.

The vertex order is untouched: one transform moves every vertex. It helps most when the cloud shows
most of the cloth; with heavy occlusion the fit can drift along the seen part (`align: false` skips it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AlignConfig:
    """The alignment's settings: the deploy section's scale_range and icp_* keys (from_params), no defaults."""

    scale_range: tuple[float, float]
    max_distance_m: float
    iterations: int
    max_rotation_deg: float

    @classmethod
    def from_params(cls, dp) -> "AlignConfig":
        """From the deploy params section."""
        return cls(tuple(dp.scale_range), dp.icp_max_distance_m, dp.icp_iterations, dp.icp_max_rotation_deg)


def _cloud(points: np.ndarray):
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))


def _icp(source: np.ndarray, target: np.ndarray, cfg: AlignConfig) -> np.ndarray:
    """4x4 rigid transform taking source onto target."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    result = reg.registration_icp(_cloud(source), _cloud(target), cfg.max_distance_m, np.eye(4),
                                  reg.TransformationEstimationPointToPoint(with_scaling=False),
                                  reg.ICPConvergenceCriteria(max_iteration=cfg.iterations))
    return np.asarray(result.transformation, dtype=np.float64)


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each row of a to its nearest row of b."""
    from scipy.spatial import cKDTree

    return cKDTree(b).query(a)[0]


def cloud_distance_m(points: np.ndarray, vertices: np.ndarray) -> float:
    """Mean distance from each point to its nearest vertex (m)."""
    return float(_nearest(points, vertices).mean())


def _rms_radius(x: np.ndarray) -> float:
    return float(np.sqrt(((x - x.mean(axis=0)) ** 2).sum(axis=1).mean()))


def align_to_cloud(vertices: np.ndarray, points: np.ndarray, cfg: AlignConfig) -> tuple[np.ndarray, dict]:
    """Vertices (V, 3) fitted onto points (N, 3) by scale + ICP, and what was done (JSON-ready)."""
    v = np.asarray(vertices, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    before = cloud_distance_m(p, v)
    seen = v[_nearest(v, p) <= cfg.max_distance_m]
    seen = seen if len(seen) >= 4 else v
    ratio = _rms_radius(p) / max(_rms_radius(seen), 1e-9)
    scale = float(np.clip(ratio, *cfg.scale_range))
    centre = v.mean(axis=0)
    scaled = centre + (v - centre) * scale
    t = _icp(scaled, p, cfg)
    r = t[:3, :3]
    angle = float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))
    rotated = angle <= cfg.max_rotation_deg
    out = scaled @ r.T + t[:3, 3] if rotated else scaled
    after = cloud_distance_m(p, out)
    applied = after <= before
    info = {"applied": bool(applied), "scale": scale if applied else 1.0,
            "rotation_deg": angle if applied and rotated else 0.0,
            "translation_m": float(np.linalg.norm(out.mean(axis=0) - centre)) if applied else 0.0,
            "rotation_refused": not rotated, "cloud_distance_before_m": before,
            "cloud_distance_after_m": after if applied else before}
    return (out if applied else v), info
