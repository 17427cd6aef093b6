"""Real captures in: a researcher's segmented point clouds become observations (no ground truth).

Accepted files: PLY or PCD (read by open3d) and NPZ with a `points` (N, 3) array, all in the
robot base frame, metres. Each cloud is checked (finite, non-empty, inside the workspace box),
voxel-downsampled and resampled exactly like simulated observations, without augmentation.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import seeds
from ..data.npz import write_npz
from ..data.observations import pack_observations
from ..data.publish import publishing
from .fusion import augment_points

SUFFIXES = (".ply", ".pcd", ".npz")


def read_capture(path: str | Path) -> np.ndarray:
    """Points (N, 3) float64 of one capture file; ValueError with a one-line reason if unreadable."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: file not found")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: unsupported extension {suffix or '(none)'} (allowed: {', '.join(SUFFIXES)})")
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                if "points" not in z.files:
                    raise ValueError(f"{path}: no 'points' array (found: {', '.join(z.files) or 'nothing'})")
                pts = np.asarray(z["points"], dtype=np.float64)
        except ValueError:
            raise
        except Exception as err:  # zip or header errors: a malformed file
            raise ValueError(f"{path}: not a readable .npz ({type(err).__name__})") from None
    else:
        import open3d as o3d

        pts = np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{path}: points must have shape (N, 3), got {tuple(pts.shape)}")
    return pts


def check_capture(path, pts: np.ndarray, lo, hi) -> None:
    """Finite, non-empty and inside the workspace box [lo, hi] (m), or a one-line ValueError."""
    if len(pts) == 0:
        raise ValueError(f"{path}: no points (empty cloud)")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise ValueError(f"{path}: {int(bad.sum())} of {len(pts)} points are NaN or infinite")
    lo, hi = np.asarray(lo), np.asarray(hi)
    outside = ((pts < lo) | (pts > hi)).any(axis=1)
    if outside.any():
        worst = pts[outside][0]
        raise ValueError(f"{path}: {int(outside.sum())} of {len(pts)} points lie outside the workspace box "
                         f"fuse.workspace_min_m = {lo.tolist()} .. fuse.workspace_max_m = {hi.tolist()} "
                         f"(e.g. {np.round(worst, 3).tolist()}); is the cloud in the robot base frame, metres?")


def ingest(paths, garment: str, fp, seed: int, out_dir: Path) -> dict:
    """Check every capture first, then write them as one observation folder; returns the manifest."""
    clouds = []
    for p in paths:
        pts = read_capture(p)
        check_capture(p, pts, fp.workspace_min_m, fp.workspace_max_m)
        clouds.append(pts)
    rows = []
    for k, (p, pts) in enumerate(zip(paths, clouds)):
        rng = np.random.default_rng(seeds.capture(seed, k))
        points, info = augment_points(rng, pts, (0.0, 0.0), 0.0, fp.voxel_m, fp.points)
        rows.append({"points": points, "positions": None, "occlusion": "real",
                     "intrinsics": np.full(6, np.nan), "cameras": np.zeros((0, 4, 4)),
                     "cameras_perturbed": np.zeros((0, 4, 4)), "visible_fraction": np.nan,
                     "source": "capture", "index": k, "frame": -1, "split": "test", "seed": seed})
    manifest = {"garment": garment, "captures": [str(p) for p in paths], "observation_shards": ["observations-0000.npz"],
                "counts": {"observations": len(rows)}, "points_per_observation": fp.points}
    with publishing(out_dir, manifest) as tmp:
        manifest["sha256"] = {"observations-0000.npz": write_npz(tmp / "observations-0000.npz",
                                                                 pack_observations(rows))}
    return manifest
