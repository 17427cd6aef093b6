"""Analytical-simulator dynamics baseline: the project's own cloth simulator started from an
estimated state and driven by the same actions as the episode.

The estimate gives positions only; the velocity is the finite difference of the last two
estimated frames over one action's duration (substeps x dt). The rigid scene (table and
obstacle boxes) is rebuilt from the episode's recorded geometry at the start frame, at rest and
upright (ObstacleSpec has a yaw only: a box that tipped over during the episode comes back upright).

Self-collision needs a start without crossings: its continuous collision detection keeps a
crossing-free state crossing-free, but it cannot untangle layers that already pass through each
other, and the impact zones of a crossed start (a learned estimate often has hundreds of crossing
edges) grow over the whole cloth at a cost of seconds per step. A start state with crossings is
therefore simulated with self-collision off (contact with the table and boxes stays on);
`start_crossings` tells the evaluation how many starts that was.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim.colliders import Collider
from ..sim.episodes import solver_for
from ..sim.intersection import crossings
from ..sim.rigid import ObstacleSpec
from ..sim.scene import ClothScene


def obstacles_from_geometry(rigid_geometry: np.ndarray) -> list[ObstacleSpec]:
    """Obstacle boxes of one frame's (K, 11) geometry rows (row 0 is the table)."""
    out = []
    for row in np.asarray(rigid_geometry)[1:]:
        c = Collider.from_array(row)
        w, _, _, z = c.quaternion / np.linalg.norm(c.quaternion)
        out.append(ObstacleSpec(tuple(map(float, c.position)), tuple(map(float, c.half_size)),
                                float(2 * np.arctan2(z, w))))
    return out


def finite_difference_velocity(history: np.ndarray, sim) -> np.ndarray:
    """Velocity (V, 3) m/s from the last two frames of a (H, V, 3) history (zero if H = 1)."""
    if len(history) < 2:
        return np.zeros_like(history[-1], dtype=np.float64)
    return (np.asarray(history[-1], np.float64) - history[-2]) / (sim.substeps * sim.dt_s)


def start_crossings(template, state: np.ndarray) -> int:
    """Crossing edges of a start state (V, 3): 0 for a state the simulator can start from as is."""
    return crossings(np.asarray(state, np.float64), template.faces, template.edges)


def simulate_rollout(template, sim, history: np.ndarray, grasp: np.ndarray, actions: np.ndarray,
                     rigid_geometry: np.ndarray, velocity: np.ndarray | None = None) -> np.ndarray:
    """States (T, V, 3) after each of T actions, starting from history[-1].

    velocity overrides the finite-difference estimate (a ground-truth start state has one).
    The end effector starts open; the first grasp index closes it on that vertex. A start with
    crossings is simulated without self-collision (see the module's docstring).
    """
    if sim.self_collision and start_crossings(template, history[-1]):
        sim = sim.model_copy(update={"self_collision": False})
    solver = solver_for(template, sim)
    scene = ClothScene(solver, np.asarray(history[-1], np.float64), table_half_size_m=sim.table_half_size_m,
                       obstacles=obstacles_from_geometry(rigid_geometry), embodiment=sim.embodiment,
                       hand_radius_m=sim.hand_radius_m)
    scene.v = np.array(finite_difference_velocity(history, sim) if velocity is None else velocity, np.float64)
    frames = []
    with np.errstate(all="ignore"):
        for g, a in zip(grasp, actions):
            if frames and not np.all(np.isfinite(frames[-1])):
                break
            scene.apply_action(int(g), a, sim.substeps)
            frames.append(scene.x.copy())
    if not np.all(np.isfinite(frames[-1])):
        # A start state the solver cannot integrate (e.g. an estimate with crossed layers): the
        # simulator's answer is its last finite state, held, so that every metric stays defined.
        last = next((f for f in reversed(frames) if np.all(np.isfinite(f))), np.asarray(history[-1], np.float64))
        frames = [f if np.all(np.isfinite(f)) else last for f in frames]
        frames += [last] * (len(actions) - len(frames))
    return np.stack(frames).astype(np.float32)


@dataclass
class AnalyticalDynamics:
    """The project's simulator from the given states (finite-difference velocities), one rigid scene per row."""

    template: object
    sim: object
    rigid_geometry: list  # (K, 11) rows per batch item, or one array for every item
    history: int = 2

    def __call__(self, histories, grasp, actions) -> np.ndarray:
        geo = self.rigid_geometry
        rows = [geo] * len(histories) if isinstance(geo, np.ndarray) else geo
        return np.stack([simulate_rollout(self.template, self.sim, h, g, a, r)
                         for h, g, a, r in zip(histories, grasp, actions, rows)])[None]
