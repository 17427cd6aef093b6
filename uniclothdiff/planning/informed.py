"""The paper's informed sampling: where to grasp and which way to pull, from the current and goal states.

Grasp vertex: sampled from softmax(|goal_i - current_i| / tau), distances and tau in metres (tau -> 0:
the most displaced vertex; the paper's tau = 1.0 is in its own, unstated units: with metres it
would be nearly uniform, so the default here is 0.01 m).
Initial direction: the inverse-distance-to-grasp weighted mean displacement of the K vertices
with the largest error, d = sum_i w_i (goal_i - current_i), w_i = 1 / (|p_g - p_i| + eps).
"""
from __future__ import annotations

import numpy as np


def keeps_grasp(held, current: np.ndarray, goal: np.ndarray, regrasp_m: float) -> bool:
    """Keep the held vertex (index, or None / -1 for none) until it is within regrasp_m of its goal."""
    return held is not None and held >= 0 and bool(np.linalg.norm(goal[held] - current[held]) > regrasp_m)


def check_goal(goal, n_vertices: int) -> np.ndarray:
    """A goal state as (V, 3) float64, or a one-line ValueError naming what is wrong."""
    g = np.asarray(goal, dtype=np.float64)
    if g.shape != (n_vertices, 3):
        raise ValueError(f"goal: shape {g.shape}, expected ({n_vertices}, 3) (one xyz per template vertex)")
    if not np.all(np.isfinite(g)):
        raise ValueError(f"goal: {int((~np.isfinite(g)).any(axis=1).sum())} vertices are not finite")
    return g


def grasp_probabilities(current: np.ndarray, goal: np.ndarray, tau: float) -> np.ndarray:
    """p(i) = softmax(|goal_i - current_i| / tau) over vertices (distances in metres)."""
    if not tau > 0:
        raise ValueError(f"tau = {tau}: must be > 0")
    d = np.linalg.norm(np.asarray(goal) - np.asarray(current), axis=1) / tau
    e = np.exp(d - d.max())
    return e / e.sum()


def informed_direction(current: np.ndarray, goal: np.ndarray, grasp: int, k: int, eps: float = 1e-3) -> np.ndarray:
    """Unit direction (3,) to pull the grasped vertex: weighted mean displacement of the K worst vertices."""
    disp = np.asarray(goal) - np.asarray(current)
    worst = np.argsort(-np.einsum("ij,ij->i", disp, disp))[:max(1, k)]
    w = 1.0 / (np.linalg.norm(current[worst] - current[grasp], axis=1) + eps)
    d = (w[:, None] * disp[worst]).sum(axis=0)
    n = np.linalg.norm(d)
    return d / n if n > 0 else np.zeros(3)
