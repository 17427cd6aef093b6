"""Action strategies for dynamics episodes (the paper's data collection).

Each returns (grasp, actions): the grasped vertex per step (-1: released) and the
end-effector displacement per step (m), with per-step magnitudes in [a_min, a_max].
- directional: displace a chosen vertex along a direction with a lifting arc (folding-oriented);
- lift_relocate: lift a vertex, carry it sideways, put it down;
- pair_fold: carry vertex i onto vertex j along an arc, then release.
"""
from __future__ import annotations

import numpy as np

STRATEGIES = ("directional", "lift_relocate", "pair_fold")
_LIFT_CLEARANCE_M = 0.01


def _pick_vertex(rng, x, boundary, boundary_share=0.7) -> int:
    if len(boundary) and rng.random() < boundary_share:
        return int(rng.choice(boundary))
    return int(rng.integers(len(x)))


def _magnitudes(rng, steps, a_min, a_max):
    return rng.uniform(a_min, a_max, size=steps)


def _keep_above_table(start, actions, floor_m):
    """Clip each step so the end effector never goes below floor_m, keeping the step's length."""
    pos = start.copy()
    out = actions.copy()
    for t, a in enumerate(actions):
        if pos[2] + a[2] < floor_m:
            length = np.linalg.norm(a)
            a = a.copy()
            a[2] = floor_m - pos[2]
            horiz = np.linalg.norm(a[:2])
            rest = max(length**2 - a[2] ** 2, 0.0)
            if horiz > 1e-12:
                a[:2] *= np.sqrt(rest) / horiz
            out[t] = a
        pos = pos + out[t]
    return out


def directional(rng, x, boundary, steps, a_min, a_max):
    """Displace one vertex along a random direction (biased toward the cloth) with a lifting arc."""
    v = _pick_vertex(rng, x, boundary)
    to_centre = x.mean(axis=0)[:2] - x[v, :2]
    base = np.arctan2(to_centre[1], to_centre[0]) if np.linalg.norm(to_centre) > 1e-6 else rng.uniform(-np.pi, np.pi)
    heading = base + rng.uniform(-np.pi / 3, np.pi / 3)
    elevation = np.linspace(rng.uniform(0.6, 1.1), rng.uniform(-0.6, -0.2), steps)
    m = _magnitudes(rng, steps, a_min, a_max)
    d = np.stack([np.cos(elevation) * np.cos(heading), np.cos(elevation) * np.sin(heading), np.sin(elevation)], 1)
    actions = _keep_above_table(x[v], d * m[:, None], _LIFT_CLEARANCE_M)
    return np.full(steps, v, dtype=np.int64), actions


def lift_relocate(rng, x, boundary, steps, a_min, a_max):
    """Lift a vertex, carry it horizontally in a random direction, lower it again."""
    v = _pick_vertex(rng, x, boundary, 0.5)
    n_up = max(1, steps // 3)
    n_down = max(1, steps // 4) if steps > 2 else 0
    n_side = steps - n_up - n_down
    heading = rng.uniform(-np.pi, np.pi)
    m = _magnitudes(rng, steps, a_min, a_max)
    d = np.zeros((steps, 3))
    d[:n_up, 2] = 1.0
    d[n_up:n_up + n_side, :2] = [np.cos(heading), np.sin(heading)]
    d[n_up + n_side:, 2] = -1.0
    actions = _keep_above_table(x[v], d * m[:, None], _LIFT_CLEARANCE_M)
    return np.full(steps, v, dtype=np.int64), actions


def pair_fold(rng, x, boundary, steps, a_min, a_max, radius_m=0.008):
    """Carry vertex i onto a far vertex j along an arc, then release for the remaining steps."""
    i = _pick_vertex(rng, x, boundary, 0.8)
    dist = np.linalg.norm(x[:, :2] - x[i, :2], axis=1)
    far = np.flatnonzero(dist >= np.quantile(dist, 0.6))
    j = int(rng.choice(far))
    start, goal = x[i].copy(), x[j] + np.array([0.0, 0.0, 2.0 * radius_m])
    span = np.linalg.norm(goal[:2] - start[:2])
    height = rng.uniform(0.25, 0.45) * span + 0.02
    s = np.linspace(0.0, 1.0, 64)
    path = start + (goal - start) * s[:, None]
    path[:, 2] += height * np.sin(np.pi * s)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arclen = np.r_[0.0, np.cumsum(seg)]
    total = arclen[-1]
    # Step length: as drawn, raised toward a_max if the fold would not finish within the budget.
    m = _magnitudes(rng, steps, a_min, a_max)
    if m.sum() < total:
        m = np.full(steps, min(a_max, total / steps))
    reach = np.minimum(np.cumsum(m), total)
    n_move = int(np.searchsorted(reach, total - 1e-9) + 1) if reach[-1] >= total - 1e-9 else steps
    n_move = min(n_move, steps)
    reach = reach[:n_move]
    pts = np.stack([np.interp(reach, arclen, path[:, k]) for k in range(3)], 1)
    actions = np.zeros((steps, 3))
    actions[:n_move] = np.diff(np.vstack([start, pts]), axis=0)
    grasp = np.full(steps, i, dtype=np.int64)
    grasp[n_move:] = -1
    return grasp, actions


def plan_actions(name, rng, x, boundary, steps, a_min, a_max, radius_m):
    """Grasp indices and actions for one episode under the named strategy."""
    if name == "directional":
        return directional(rng, x, boundary, steps, a_min, a_max)
    if name == "lift_relocate":
        return lift_relocate(rng, x, boundary, steps, a_min, a_max)
    if name == "pair_fold":
        return pair_fold(rng, x, boundary, steps, a_min, a_max, radius_m)
    raise ValueError(f"strategy {name!r} is not one of {STRATEGIES}")
