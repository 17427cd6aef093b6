"""Multi-view fusion of segmented depth into one cloth point cloud, and its training augmentation.

Views are back-projected with the poses the pipeline believes (the calibrated, i.e.
perturbed, extrinsics), not the ones the images were rendered from: that mismatch is what
makes fused real-world clouds disagree between views.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from . import exact
from .cameras import Intrinsics


def backproject(depth, mask, intrinsics: Intrinsics, world_from_camera) -> np.ndarray:
    """World points (N, 3) float64 of the pixels with depth > 0 and mask true."""
    depth = np.asarray(depth)
    v, u = np.nonzero((depth > 0) & np.asarray(mask, dtype=bool))
    z = depth[v, u].astype(np.float64)
    p = np.stack([(u - intrinsics.cx) / intrinsics.fx * z, (v - intrinsics.cy) / intrinsics.fy * z, z], axis=1)
    T = np.asarray(world_from_camera, dtype=np.float64)
    return exact.matmul(p, T[:3, :3].T) + T[:3, 3]


def fuse_views(rng: np.random.Generator, frames_depth_list: Sequence, masks: Sequence, intrinsics,
               perturbed_poses: Sequence) -> np.ndarray:
    """Concatenated world points (N, 3) of every view, each back-projected with its perturbed pose.

    rng is accepted for a uniform stage signature; back-projection itself is deterministic.
    """
    del rng
    n = len(frames_depth_list)
    Ks = [intrinsics] * n if isinstance(intrinsics, Intrinsics) else list(intrinsics)
    if not (len(masks) == len(Ks) == len(perturbed_poses) == n):
        raise ValueError("fuse_views needs one mask, intrinsics and pose per depth image")
    parts = [backproject(d, m, K, T) for d, m, K, T in zip(frames_depth_list, masks, Ks, perturbed_poses)]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def voxel_down_sample(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Points averaged per voxel of edge voxel_m (open3d), float64."""
    import open3d as o3d  # here, not at the top: importing this module stays light (the serving path)

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    return np.asarray(pc.voxel_down_sample(voxel_m).points)


def drop_holes(rng: np.random.Generator, points: np.ndarray, ratio: float, n_holes: int = 6) -> np.ndarray:
    """Keep-mask that removes about ratio of the points as a few compact holes.

    Real fused clouds miss whole patches (specular spots, occlusion edges, fusion gaps), not
    scattered single points; uniform dropout before resampling would just be another random subset.
    """
    m = len(points)
    n_remove = int(round(ratio * m))
    keep = np.ones(m, dtype=bool)
    if n_remove == 0 or m < 2:
        return keep
    n_remove = min(n_remove, m - 1)
    tree = cKDTree(points)
    per_hole = max(1, int(np.ceil(n_remove / n_holes)))
    removed = 0
    while removed < n_remove:
        centre = points[rng.choice(np.flatnonzero(keep))]
        _, idx = tree.query(centre, k=min(m, per_hole + (m - int(keep.sum()))))
        idx = np.atleast_1d(idx)
        fresh = idx[keep[idx]][: min(per_hole, n_remove - removed)]
        keep[fresh] = False
        removed += len(fresh)
    return keep


def augment_points(rng: np.random.Generator, points, dropout=(0.1, 0.2), jitter_m: float = 0.002,
                   voxel_m: float = 0.004, n_points: int = 2048) -> tuple[np.ndarray, dict]:
    """Voxel-downsample, drop holes, jitter and resample a cloud to exactly n_points float32 points.

    Dropout comes after the voxel grid: before it, a 4 mm voxel holding many pixels survives any
    dropout ratio and the augmentation would do nothing.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError("no cloth points visible")
    info = {"n_input": len(pts)}
    if voxel_m > 0:
        pts = voxel_down_sample(pts, voxel_m)
    info["n_after_voxel"] = len(pts)
    ratio = float(rng.uniform(*dropout))
    pts = pts[drop_holes(rng, pts, ratio)]
    info.update(dropout=ratio, n_after_dropout=len(pts))
    if jitter_m > 0:
        pts = pts + jitter_m * rng.standard_normal(pts.shape, dtype=np.float32)  # float32 draws are ~2x cheaper
    m = len(pts)
    if m >= n_points:
        idx = rng.choice(m, n_points, replace=False)
    else:
        # Every point once plus random repeats, shuffled so repeats are not all at the end.
        idx = rng.permutation(np.concatenate([np.arange(m), rng.integers(0, m, n_points - m)]))
    info["n_unique"] = min(m, n_points)
    return pts[idx].astype(np.float32), info
