"""Episodes and perception states: packing into shards and reading them back.

An episode shard holds several variable-length episodes concatenated along time, with
`frame_offsets` marking where each starts; a perception shard stacks settled states.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from .npz import read_manifest, read_npz


@dataclass(frozen=True)
class Episode:
    """One dynamics episode: states after each step (index 0 = start) and the actions between them."""

    positions: np.ndarray  # (T+1, V, 3) float32, m
    actions: np.ndarray  # (T, 3) float32, end-effector displacement per step, m
    grasp: np.ndarray  # (T,) int64, grasped vertex per step, -1 none
    ee_positions: np.ndarray  # (T+1, 3) float32, m
    rigid_geometry: np.ndarray  # (T+1, K, 11) float64, Collider.as_array rows, table first
    garment: str
    seed: int
    index: int
    strategy: str
    split: str  # "train" | "test"

    @property
    def n_steps(self) -> int:
        return len(self.actions)


@dataclass(frozen=True)
class PerceptionState:
    """A cloth dropped by a random pick-and-place and settled, with the rigid scene around it."""

    positions: np.ndarray  # (V, 3) float32, m
    rigid_geometry: np.ndarray  # (K, 11) float64
    garment: str
    seed: int
    index: int
    split: str  # "train" | "test"


def _pad_geometry(items, key, per_frame: bool):
    k_max = max(a[key].shape[-2] for a in items)
    out = []
    for a in items:
        g = a[key]
        pad = np.full(g.shape[:-2] + (k_max - g.shape[-2], 11), np.nan)
        out.append(np.concatenate([g, pad], axis=-2))
    return np.concatenate(out) if per_frame else np.stack(out)


def pack_episodes(items, splits) -> dict[str, np.ndarray]:
    """Arrays of one episode shard from simulated items (sim.episodes.Item with arrays)."""
    arrays = [it.arrays for it in items]
    lengths = np.array([len(a["actions"]) for a in arrays], dtype=np.int64)
    return {
        "positions": np.concatenate([a["positions"] for a in arrays]),
        "actions": np.concatenate([a["actions"] for a in arrays]),
        "grasp": np.concatenate([a["grasp"] for a in arrays]).astype(np.int64),
        "ee_positions": np.concatenate([a["ee_positions"] for a in arrays]),
        "rigid_geometry": _pad_geometry(arrays, "rigid_geometry", per_frame=True),
        "frame_offsets": np.r_[0, np.cumsum(lengths + 1)].astype(np.int64),
        "index": np.array([it.index for it in items], dtype=np.int64),
        "seed": np.array([it.seed for it in items], dtype=np.int64),
        "strategy": np.array([a["strategy"] for a in arrays]),
        "split": np.array(splits),
    }


def pack_perception(items, splits) -> dict[str, np.ndarray]:
    """Arrays of one perception shard."""
    arrays = [it.arrays for it in items]
    return {
        "positions": np.stack([a["positions"] for a in arrays]),
        "rigid_geometry": _pad_geometry(arrays, "rigid_geometry", per_frame=False),
        "index": np.array([it.index for it in items], dtype=np.int64),
        "seed": np.array([it.seed for it in items], dtype=np.int64),
        "split": np.array(splits),
    }


def _strip(g: np.ndarray) -> np.ndarray:
    keep = ~np.isnan(g[..., 0])
    return g[..., keep.all(axis=tuple(range(keep.ndim - 1))), :] if g.ndim == 3 else g[keep]


def read_episodes(path: str | Path, split: str | None = None) -> Iterator[Episode]:
    """Episodes of a simulate output folder (data/simulate/<garment>), optionally one split."""
    path = Path(path)
    manifest = read_manifest(path)
    for shard in manifest["episode_shards"]:
        z = read_npz(path / shard)
        off = z["frame_offsets"]
        for k in range(len(z["index"])):
            if split is not None and z["split"][k] != split:
                continue
            a, b = off[k], off[k + 1]
            sa, sb = a - k, b - k - 1  # step offsets: each episode has one fewer step than frames
            yield Episode(z["positions"][a:b], z["actions"][sa:sb], z["grasp"][sa:sb], z["ee_positions"][a:b],
                          _strip(z["rigid_geometry"][a:b]), manifest["garment"], int(z["seed"][k]),
                          int(z["index"][k]), str(z["strategy"][k]), str(z["split"][k]))


def read_perception_states(path: str | Path) -> Iterator[PerceptionState]:
    """Settled perception states of a simulate output folder."""
    path = Path(path)
    manifest = read_manifest(path)
    for shard in manifest["perception_shards"]:
        z = read_npz(path / shard)
        for k in range(len(z["index"])):
            yield PerceptionState(z["positions"][k], _strip(z["rigid_geometry"][k]), manifest["garment"],
                                  int(z["seed"][k]), int(z["index"][k]), str(z["split"][k]))
