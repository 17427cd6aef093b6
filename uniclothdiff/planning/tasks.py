"""Simulated manipulation tasks: a goal made by executing a scripted action sequence in the simulator
from the trial's own initial state, so every goal is reachable with the planner's action space
(per-step end-effector displacements of at most action_max on one grasped vertex).

Landmarks (corners, edge middles, sleeve tips, hem corners, shoulders, centre) are vertex
indices found on the rest template; targets are where those vertices are at the moment.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TASKS = {
    "square": ("lift", "fold_corner", "fold_half", "rotate", "pull"),
    "shirt": ("lift", "fold_half", "sleeves_in", "rotate", "pull"),
}


@dataclass(frozen=True)
class Move:
    """Carry `vertex` to `target` (m) along an arc `lift_m` high, then release it (or keep holding)."""

    vertex: int
    target: np.ndarray
    lift_m: float
    release: bool = True


def landmarks(template) -> dict[str, int]:
    """Named vertices of the rest template (front layer for a shirt)."""
    v = np.asarray(template.vertices, dtype=np.float64)
    layer = np.asarray(getattr(template, "layer", np.zeros(len(v))))
    pick = np.flatnonzero(layer == 1) if (layer == 1).any() else np.arange(len(v))
    p = v[pick]
    arg = lambda score: int(pick[int(np.argmax(score))])  # noqa: E731
    c = p[:, :2].mean(axis=0)
    marks = {"centre": int(pick[int(np.argmin(np.linalg.norm(p[:, :2] - c, axis=1)))]),
             "corner_ll": arg(-p[:, 0] - p[:, 1]), "corner_ur": arg(p[:, 0] + p[:, 1]),
             "corner_lr": arg(p[:, 0] - p[:, 1]), "corner_ul": arg(-p[:, 0] + p[:, 1]),
             "edge_right": arg(p[:, 0] - 3 * np.abs(p[:, 1] - c[1]))}
    if (layer == 1).any():  # shirt: sleeves are the x extremes; hem the lowest row; shoulders the highest
        body = np.abs(p[:, 0] - c[0]) <= 0.5 * np.ptp(p[p[:, 1] <= p[:, 1].min() + 1e-6, 0]) + 1e-6
        hem = p[:, 1] <= p[:, 1].min() + 1e-6
        top = body & (p[:, 1] >= p[body, 1].max() - 1e-6)
        marks.update(sleeve_left=arg(-p[:, 0]), sleeve_right=arg(p[:, 0]),
                     hem_left=arg(np.where(hem, -p[:, 0], -np.inf)), hem_right=arg(np.where(hem, p[:, 0], -np.inf)),
                     shoulder_left=arg(np.where(top, -p[:, 0], -np.inf)),
                     shoulder_right=arg(np.where(top, p[:, 0], -np.inf)))
    return marks


def task_moves(task: str, template, x: np.ndarray, clearance_m: float = 0.01) -> list[Move]:
    """The scripted moves of a task from the current state x (V, 3)."""
    m = landmarks(template)
    on = lambda k: x[m[k]] + [0.0, 0.0, clearance_m]  # noqa: E731 (onto a landmark, just above it)
    centre = x[:, :2].mean(axis=0)
    if task == "lift":
        return [Move(m["centre"], x[m["centre"]] + [0.0, 0.0, 0.12], 0.0, release=False)]
    if task == "fold_corner":
        return [Move(m["corner_ll"], on("corner_ur"), 0.1)]
    if task == "fold_half":
        if "hem_left" in m:
            return [Move(m["hem_left"], on("shoulder_left"), 0.1), Move(m["hem_right"], on("shoulder_right"), 0.1)]
        return [Move(m["corner_ll"], on("corner_ul"), 0.08), Move(m["corner_lr"], on("corner_ur"), 0.08)]
    if task == "sleeves_in":
        return [Move(m[k], on("centre"), 0.06) for k in ("sleeve_left", "sleeve_right")]
    if task == "pull":
        e = x[m["edge_right"]]
        out = np.r_[(e[:2] - centre) / max(np.linalg.norm(e[:2] - centre), 1e-9), 0.0]
        return [Move(m["edge_right"], e + 0.1 * out, 0.02)]
    if task == "rotate":
        e, ang = x[m["edge_right"]], np.deg2rad(30.0)
        r = e[:2] - centre
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]) @ r
        return [Move(m["edge_right"], np.r_[centre + rot, e[2]], 0.02)]
    raise ValueError(f"task = {task!r}: not one of {sorted(set(TASKS['square']) | set(TASKS['shirt']))}")


def arc_actions(start: np.ndarray, target: np.ndarray, lift_m: float, max_step_m: float) -> np.ndarray:
    """Per-step displacements (n, 3) along a sine arc from start to target, each at most max_step_m."""
    # The arc's speed peaks at sqrt(L^2 + (pi lift)^2) per unit of s: enough steps keep every one in bounds.
    n = max(1, int(np.ceil(np.hypot(np.linalg.norm(target - start), np.pi * lift_m) / max_step_m)))
    while True:
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        path = start + (target - start) * s
        path[:, 2] += lift_m * np.sin(np.pi * s[:, 0])
        steps = np.diff(path, axis=0)
        if np.linalg.norm(steps, axis=1).max() <= max_step_m:
            return steps
        n += 1


def execute_task(scene, task: str, template, max_step_m: float, substeps: int, settle_s: float = 0.5) -> int:
    """Run a task's scripted moves on a scene (each move planned from the state it starts in).

    Returns the number of actions used. Released moves end with the cloth settled.
    """
    used = 0
    for k in range(len(task_moves(task, template, scene.x))):
        move = task_moves(task, template, scene.x)[k]  # targets from the live state: landmarks move
        for a in arc_actions(scene.x[move.vertex], move.target, move.lift_m, max_step_m):
            scene.apply_action(move.vertex, a, substeps)
            used += 1
        if move.release:
            scene.release()
            scene.settle(settle_s)
    return used
