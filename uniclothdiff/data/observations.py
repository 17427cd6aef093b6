"""Observations: fused cloth point clouds with their cameras, from simulation or real captures.

A fuse (or ingest) output folder holds shards `observations-*.npz` and a manifest.json;
`read_observations` is the only reader the rest of the project uses.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from .npz import read_manifest, read_npz

OCCLUSIONS = ("self", "external", "combined", "real")


@dataclass(frozen=True)
class Observation:
    """One fused, segmented cloth point cloud (world frame, m) and what produced it."""

    points: np.ndarray  # (P, 3) float32
    positions: np.ndarray | None  # (V, 3) float32 ground truth; None for real captures
    occlusion: str  # "self" | "external" | "combined" | "real"
    intrinsics: np.ndarray  # (6,) width, height, fx, fy, cx, cy (NaN when unknown)
    cameras: np.ndarray  # (C, 4, 4) world_from_camera, true poses
    cameras_perturbed: np.ndarray  # (C, 4, 4) the miscalibrated poses used for fusion
    visible_fraction: float  # share of mesh vertices seen by at least one camera (NaN when unknown)
    garment: str
    source: str  # "perception" | "episode" (first frames) | "manipulation" (inside a training episode) | "capture"
    index: int  # perception-state or episode index (capture number for real data)
    frame: int  # frame within the episode; -1 otherwise
    split: str  # "train" | "test"
    seed: int


FIELDS = ("points", "positions", "occlusion", "intrinsics", "cameras", "cameras_perturbed", "visible_fraction",
          "source", "index", "frame", "split", "seed")


def pack_observations(rows: list[dict]) -> dict[str, np.ndarray]:
    """Arrays of one observation shard from per-observation dicts (positions may be absent)."""
    out = {}
    for key in FIELDS:
        if key == "positions" and rows[0].get("positions") is None:
            continue
        out[key] = np.stack([np.asarray(r[key]) for r in rows])
    out["points"] = out["points"].astype(np.float32)
    if "positions" in out:
        out["positions"] = out["positions"].astype(np.float32)
    return out


def read_observations(path: str | Path, split: str | None = None) -> Iterator[Observation]:
    """Observations of a fuse or ingest output folder, optionally one split."""
    path = Path(path)
    manifest = read_manifest(path)
    for shard in manifest["observation_shards"]:
        z = read_npz(path / shard)
        for k in range(len(z["points"])):
            if split is not None and z["split"][k] != split:
                continue
            yield Observation(z["points"][k], z["positions"][k] if "positions" in z else None,
                              str(z["occlusion"][k]), z["intrinsics"][k], z["cameras"][k],
                              z["cameras_perturbed"][k], float(z["visible_fraction"][k]), manifest["garment"],
                              str(z["source"][k]), int(z["index"][k]), int(z["frame"][k]), str(z["split"][k]),
                              int(z["seed"][k]))
