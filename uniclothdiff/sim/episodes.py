"""Dynamics episodes and perception states: seeded, checked, rejected and redrawn when bad.

Every random draw of item `index` comes from its simulation stream (seeds.simulation: seed, garment,
kind, index, attempt), so a worker computes the same bytes wherever and whenever it runs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import seeds
from . import strategies
from .cloth import ClothSolver
from .intersection import crossings
from .rigid import ObstacleSpec
from .scene import ClothScene, cloth_params

REJECTION_REASONS = ("non-finite", "overstretched", "self-intersecting", "penetrates")
_SOLVERS: dict[tuple, ClothSolver] = {}


def item_rng(seed: int, garment: str, kind: str, index: int, attempt: int) -> np.random.Generator:
    """Generator for one item; independent of worker count and scheduling."""
    return np.random.default_rng(seeds.simulation(seed, garment, kind, index, attempt))


def solver_for(template, sim) -> ClothSolver:
    """The factorised solver of a template, built once per process."""
    params = cloth_params(sim)
    key = (template.name, template.n_vertices, hash(template.vertices.tobytes()), params)
    if key not in _SOLVERS:
        _SOLVERS.clear()
        _SOLVERS[key] = ClothSolver(template.vertices, template.faces, template.edges, template.mass, params)
    return _SOLVERS[key]


def initial_positions(template, rng, margin_m: float, yaw_range_deg: float = 180.0) -> np.ndarray:
    """The flat template turned by a random yaw (within +-yaw_range_deg) and shifted a little on the table.

    A symmetric cloth (a square has 8 symmetries) turned by any angle has no identifiable vertex
    order, so a vertex-ordered estimate would be ill-posed; a robot usually lays it out roughly aligned.
    """
    yaw = np.deg2rad(rng.uniform(-yaw_range_deg, yaw_range_deg))
    c, s = np.cos(yaw), np.sin(yaw)
    x = template.vertices.astype(np.float64) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    x[:, :2] += rng.uniform(-0.05, 0.05, size=2)
    x[:, 2] += margin_m
    return x


def random_obstacles(rng, x, probability: float, table_half) -> list[ObstacleSpec]:
    """With the given probability, one box on the table beside the cloth (where a fold may reach it)."""
    if rng.random() >= probability:
        return []
    half = rng.uniform(0.02, 0.04, size=3)
    centre = x[:, :2].mean(axis=0)
    radius = np.linalg.norm(x[:, :2] - centre, axis=1).max()
    ang = rng.uniform(-np.pi, np.pi)
    pos = centre + (radius + half[:2].max() + 0.01) * np.array([np.cos(ang), np.sin(ang)])
    pos = np.clip(pos, -np.asarray(table_half) + 0.05, np.asarray(table_half) - 0.05)
    return [ObstacleSpec((float(pos[0]), float(pos[1]), float(half[2])), tuple(float(h) for h in half),
                         float(rng.uniform(-np.pi, np.pi)))]


def rejection_reason(scene: ClothScene, max_strain: float) -> str | None:
    """Why a state may not be saved, or None. The reason starts with one of REJECTION_REASONS."""
    x = scene.x
    if not np.all(np.isfinite(x)):
        return "non-finite positions"
    strain = float(scene.solver.edge_strain(x).max())
    if strain > max_strain:
        return f"overstretched (edge strain {strain:.2f} > {max_strain})"
    # The state as saved (float32) too: a vertex resting nanometres from a triangle can round through it.
    saved = x.astype(np.float32).astype(np.float64)
    n_cross = max(crossings(x, scene.solver.faces, scene.solver.edges),
                  crossings(saved, scene.solver.faces, scene.solver.edges))
    if n_cross:
        return f"self-intersecting ({n_cross} edge-triangle crossings)"
    for k, c in enumerate(scene.world.colliders()):
        phi = c.signed_distance(x)[0].min()
        if phi < -1e-3:
            return f"penetrates {'the table' if k == 0 else 'an obstacle'} by {-phi * 1e3:.1f} mm"
    return None


@dataclass
class Item:
    """One simulated episode or perception state, or the reasons it was given up."""

    index: int
    attempt: int
    seed: int
    arrays: dict | None
    rejected: list
    time_steps: int = 0    # of the kept attempt
    steps_halved: int = 0  # of those, redone as half steps


def _new_scene(template, sim, rng):
    solver = solver_for(template, sim)
    x = initial_positions(template, rng, sim.collision_margin_m, sim.yaw_range_deg)
    obstacles = random_obstacles(rng, x, sim.obstacle_probability, sim.table_half_size_m)
    return ClothScene(solver, x, table_half_size_m=sim.table_half_size_m, obstacles=obstacles,
                      embodiment=sim.embodiment, hand_radius_m=sim.hand_radius_m)


def _episode_once(template, sim, rng):
    scene = _new_scene(template, sim, rng)
    scene.settle(0.1)
    steps = int(rng.integers(sim.steps_min, sim.steps_max + 1))
    mix = sim.strategy_mix
    w = np.array([mix.directional, mix.lift_relocate, mix.pair_fold])
    name = strategies.STRATEGIES[int(rng.choice(3, p=w / w.sum()))]
    grasp, actions = strategies.plan_actions(name, rng, scene.x, template.boundary, steps, sim.action_min_m,
                                             sim.action_max_m, sim.collision_thickness_m)
    frames, ee, geometry = [scene.x.copy()], [scene.x[grasp[0]].copy()], [scene.world.geometry()]
    for t in range(steps):
        scene.apply_action(grasp[t], actions[t], sim.substeps)
        reason = rejection_reason(scene, sim.max_strain)
        if reason:
            return None, f"step {t + 1}: {reason}", scene
        frames.append(scene.x.copy())
        ee.append(scene.ee_position)
        geometry.append(scene.world.geometry())
    return {"positions": np.stack(frames).astype(np.float32), "actions": actions.astype(np.float32),
            "grasp": grasp, "ee_positions": np.stack(ee).astype(np.float32),
            "rigid_geometry": np.stack(geometry), "strategy": name}, None, scene


def _perception_once(template, sim, rng):
    scene = _new_scene(template, sim, rng)
    vertex = int(rng.integers(template.n_vertices))
    scene.grasp(vertex)
    lift = rng.uniform(*sim.drop_height_m)
    n_up = max(1, int(np.ceil(lift / sim.action_max_m)))
    for _ in range(n_up):
        scene.move([0.0, 0.0, lift / n_up], sim.substeps)
    heading, dist = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 0.15)
    n_side = max(1, int(np.ceil(dist / sim.action_max_m)))
    for _ in range(n_side):
        scene.move([np.cos(heading) * dist / n_side, np.sin(heading) * dist / n_side, 0.0], sim.substeps)
    scene.release()
    scene.world.move_end_effector(scene.ee_position + [0.0, 0.0, 0.3])
    scene.settle(sim.settle_s, sim.rest_speed_m_s)
    reason = rejection_reason(scene, sim.max_strain)
    if reason:
        return None, reason, scene
    return {"positions": scene.x.astype(np.float32), "rigid_geometry": scene.world.geometry()}, None, scene


def simulate_item(template, sim, seed: int, garment: str, kind: str, index: int) -> Item:
    """Simulate one item, redrawing (next attempt's seed) until it passes the checks."""
    rejected = []
    run = _episode_once if kind == "episode" else _perception_once
    for attempt in range(sim.max_attempts):
        rng = item_rng(seed, garment, kind, index, attempt)
        item_seed = int(rng.bit_generator.seed_seq.generate_state(1)[0])
        with np.errstate(all="ignore"):
            arrays, reason, scene = run(template, sim, rng)
        if arrays is not None:
            return Item(index, attempt, item_seed, arrays, rejected, scene.steps_taken, scene.steps_halved)
        rejected.append({"index": index, "attempt": attempt, "reason": reason})
    return Item(index, sim.max_attempts, -1, None, rejected)
