"""A few predictions of the evaluate stage kept for the report's qualitative figures.

Perception: the first held-out observation of each occlusion type (its fused cloud, the truth and
every method's estimate). Dynamics: for each input (ground truth, perceived), the case whose DDM
error is the median over cases (representative, not the best), at its first, middle and last
step. Everything lands in one small npz per garment (`examples.npz`, read with data.read_npz).
"""
from __future__ import annotations

import numpy as np


def perception_examples(observations: list, estimates: dict, per_type: int = 1) -> dict:
    """Arrays of `per_type` observations of each occlusion type, in the observations' order."""
    picked, seen = [], {}
    for k, o in enumerate(observations):
        if seen.get(o.occlusion, 0) < per_type:
            seen[o.occlusion] = seen.get(o.occlusion, 0) + 1
            picked.append(k)
    out = {"perception_points": np.stack([observations[k].points for k in picked]).astype(np.float32),
           "perception_truth": np.stack([observations[k].positions for k in picked]).astype(np.float32),
           "perception_occlusion": np.array([observations[k].occlusion for k in picked]),
           "perception_methods": np.array(list(estimates))}
    for name, est in estimates.items():
        out[f"perception_{name}"] = np.asarray(est)[picked].astype(np.float32)
    return out


def median_case(rollout: np.ndarray, truth: np.ndarray) -> int:
    """Index of the case whose mean per-vertex squared error (first sample) is the median."""
    err = np.mean(np.sum((rollout[0] - truth) ** 2, axis=-1), axis=(1, 2))
    return int(np.argsort(err)[(len(err) - 1) // 2])


def dynamics_examples(key: str, rollouts: dict, cases: list, history: np.ndarray, reference: str = "ddm") -> dict:
    """Arrays of the median case of one input (key: dynamics_gt | dynamics_perceived)."""
    truth = np.stack([c.truth for c in cases])
    b = median_case(rollouts[reference], truth)
    horizon = truth.shape[1]
    steps = np.unique([0, (horizon - 1) // 2, horizon - 1])
    out = {f"{key}_history": history[b].astype(np.float32), f"{key}_truth": truth[b, steps].astype(np.float32),
           f"{key}_steps": steps + 1, f"{key}_episode": np.int64(cases[b].episode.index),
           f"{key}_grasp": np.asarray(cases[b].grasp)[steps], f"{key}_methods": np.array(list(rollouts))}
    for name, pred in rollouts.items():
        out[f"{key}_{name}"] = pred[0, b, steps].astype(np.float32)
    return out
