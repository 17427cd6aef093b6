"""Ray-cast depth images of the cloth and the rigid scene (open3d / Embree).

The cloth mesh is one geometry and every rigid shape (table, obstacles, occluders) is
merged into a second, so a hit is labelled cloth or not by its geometry id: the label a
perfect segmentation network would give.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np
import open3d as o3d

from . import exact
from .cameras import Intrinsics, pixel_directions

_SPHERE_RESOLUTION = 16


@dataclass(frozen=True)
class Frame:
    """One noiseless rendered view."""

    depth: np.ndarray  # (H, W) float32, camera-frame z in metres, 0 where the ray hits nothing
    is_cloth: np.ndarray  # (H, W) bool, the first hit is on the cloth
    cos_incidence: np.ndarray  # (H, W) float32, |cos| of the angle between the ray and the hit normal


@lru_cache(maxsize=1)
def _unit_box() -> tuple[np.ndarray, np.ndarray]:
    m = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 1.0)
    return np.asarray(m.vertices) - 0.5, np.asarray(m.triangles)  # the cube [-0.5, 0.5]^3


@lru_cache(maxsize=1)
def _unit_sphere() -> tuple[np.ndarray, np.ndarray]:
    m = o3d.geometry.TriangleMesh.create_sphere(1.0, resolution=_SPHERE_RESOLUTION)
    return np.asarray(m.vertices), np.asarray(m.triangles)


def shape_triangles(rows) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate (K, 11) rigid rows (box / sphere, NaN rows skipped) into vertices and triangles."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 11)
    rows = rows[~np.isnan(rows[:, 0])]
    verts, tris, offset = [], [], 0
    for r in rows:  # one iteration per shape, a handful per scene
        if r[0] == 0:
            v, t = _unit_box()
            v = v * (2.0 * r[8:11])
        elif r[0] == 1:
            v, t = _unit_sphere()
            v = v * r[8]
        else:
            raise ValueError(f"unknown shape kind {r[0]} (0 box, 1 sphere)")
        verts.append(exact.matmul(v, exact.quat_to_matrix(r[4:8]).T) + r[1:4])
        tris.append(t + offset)
        offset += len(v)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(verts), np.concatenate(tris)


@lru_cache(maxsize=8)
def _inverse_norms(intrinsics: Intrinsics) -> np.ndarray:
    return (1.0 / np.linalg.norm(pixel_directions(intrinsics), axis=-1)).astype(np.float32)


def _as_list(intrinsics, n: int) -> list[Intrinsics]:
    return [intrinsics] * n if isinstance(intrinsics, Intrinsics) else list(intrinsics)


class SceneGeometry:
    """The cloth plus rigid shapes, ready to ray-cast from any camera."""

    def __init__(self, cloth_vertices, cloth_faces, rigid, occluders=()):
        self.cloth_vertices = np.asarray(cloth_vertices, dtype=np.float64)
        faces = np.asarray(cloth_faces)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.cloth_id = self.scene.add_triangles(
            o3d.core.Tensor(self.cloth_vertices.astype(np.float32)),
            o3d.core.Tensor(faces.astype(np.uint32)))
        occ = np.asarray(occluders, dtype=np.float64).reshape(-1, 11)
        rows = np.concatenate([np.asarray(rigid, dtype=np.float64).reshape(-1, 11), occ])
        v, t = shape_triangles(rows)
        self.rigid_id = None
        if len(t):
            self.rigid_id = self.scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                                                     o3d.core.Tensor(t.astype(np.uint32)))

    def cast(self, origins, directions) -> dict[str, np.ndarray]:
        """First hits of rays (..., 3): t_hit in units of |direction|, geometry_ids, primitive_normals."""
        rays = np.concatenate([np.broadcast_to(origins, np.shape(directions)), directions], axis=-1)
        out = self.scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays, dtype=np.float32)))
        return {k: out[k].numpy() for k in ("t_hit", "geometry_ids", "primitive_normals")}

    def cloth_window(self, intrinsics: Intrinsics, world_from_camera, margin_px: int = 2):
        """Pixel rows and columns (v0, v1, u0, u1) bounding the cloth's projection plus a margin."""
        T = np.asarray(world_from_camera, dtype=np.float64)
        p = exact.matmul(self.cloth_vertices - T[:3, 3], T[:3, :3])
        if np.any(p[:, 2] <= 1e-6):  # a vertex behind the camera: its projection is unbounded
            return 0, intrinsics.height, 0, intrinsics.width
        # The image of a triangle in front of the camera is the triangle of its projected vertices.
        u = intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx
        v = intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy
        u0, u1 = int(np.floor(u.min())) - margin_px, int(np.ceil(u.max())) + margin_px + 1
        v0, v1 = int(np.floor(v.min())) - margin_px, int(np.ceil(v.max())) + margin_px + 1
        return (min(max(v0, 0), intrinsics.height), min(max(v1, 0), intrinsics.height),
                min(max(u0, 0), intrinsics.width), min(max(u1, 0), intrinsics.width))

    def render(self, intrinsics: Intrinsics, world_from_camera, cloth_window: bool = False) -> Frame:
        """Noiseless depth, cloth mask and incidence cosine seen by one camera.

        cloth_window=True casts rays only around the cloth (see cloth_window) and leaves the
        rest of the image empty: the cloth mask is unchanged, the cost falls with the cloth's
        share of the image.
        """
        T = np.asarray(world_from_camera, dtype=np.float64)
        h, w = intrinsics.height, intrinsics.width
        v0, v1, u0, u1 = self.cloth_window(intrinsics, T) if cloth_window else (0, h, 0, w)
        depth = np.zeros((h, w), dtype=np.float32)
        cos = np.zeros((h, w), dtype=np.float32)
        is_cloth = np.zeros((h, w), dtype=bool)
        if v1 <= v0 or u1 <= u0:
            return Frame(depth, is_cloth, cos)
        # Camera-frame directions have z = 1, so the hit distance in direction units is the depth itself.
        d_cam = pixel_directions(intrinsics, "float32")[v0:v1, u0:u1]
        rays = np.empty(d_cam.shape[:2] + (6,), dtype=np.float32)  # filled in place: the per-view hot path
        rays[..., :3] = T[:3, 3]
        rays[..., 3:] = exact.matmul(d_cam, T[:3, :3].T.astype(np.float32))
        out = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = out["t_hit"].numpy()
        found = np.isfinite(t)
        depth[v0:v1, u0:u1] = np.where(found, t, np.float32(0.0))
        # |n . d| / |d| with d in world axes equals |(R^T n) . d_cam| / |d_cam|; the norms are per-pixel constants.
        n_cam = exact.matmul(out["primitive_normals"].numpy(), T[:3, :3].astype(np.float32))
        dot = n_cam[..., 0] * d_cam[..., 0] + n_cam[..., 1] * d_cam[..., 1] + n_cam[..., 2] * d_cam[..., 2]
        c = np.abs(dot) * _inverse_norms(intrinsics)[v0:v1, u0:u1]
        c[~found] = 0.0
        cos[v0:v1, u0:u1] = c
        is_cloth[v0:v1, u0:u1] = found & (out["geometry_ids"].numpy() == self.cloth_id)
        return Frame(depth, is_cloth, cos)

    def visible_vertices(self, world_from_camera_list: Sequence, intrinsics, tol_m: float = 0.005) -> np.ndarray:
        """(V,) bool: the cloth vertex is in view and unoccluded in at least one camera."""
        poses = np.asarray(world_from_camera_list, dtype=np.float64).reshape(-1, 4, 4)
        x = self.cloth_vertices
        seen = np.zeros(len(x), dtype=bool)
        for T, K in zip(poses, _as_list(intrinsics, len(poses))):  # one iteration per camera
            p = exact.matmul(x - T[:3, 3], T[:3, :3])  # camera-frame coordinates
            z = p[:, 2]
            front = z > 1e-9
            zs = np.where(front, z, 1.0)
            u, v = K.fx * p[:, 0] / zs + K.cx, K.fy * p[:, 1] / zs + K.cy
            # Pixel centres sit at integer coordinates, so the image spans [-0.5, size - 0.5).
            inside = front & (u >= -0.5) & (u < K.width - 0.5) & (v >= -0.5) & (v < K.height - 0.5)
            # Rays aimed straight at the vertices: t_hit = 1 means the first hit is the vertex itself.
            dirs = x - T[:3, 3]
            dist = exact.norm(dirs)
            t = self.cast(T[:3, 3], dirs)["t_hit"].astype(np.float64)
            seen |= inside & (t * dist >= dist - tol_m)
        return seen
