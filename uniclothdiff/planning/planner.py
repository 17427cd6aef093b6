"""Sampling-based MPC over end-effector action sequences: CEM (the paper) or MPPI, batched.

One replan: sample a grasp vertex from the informed softmax, start the action mean along the
informed direction, then for a few iterations draw N sequences, push all of them through the
dynamics model in one batch, score the predicted final states and refit the sampling
distribution (CEM: mean/std of the elites; MPPI: exponentially weighted mean). Actions are
clipped to the per-step bound and so that the grasped vertex stays above the table.

Every population holds the current mean and the hold: the all-zero sequence, which leaves the
garment where it is. The hold is scored like any other candidate (and may be an elite), so a
planner at its goal can choose to stay; Plan.hold says it did (the trials count such replans as
ones without predicted improvement).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .costs import CostWeights, plan_costs
from .informed import check_goal, grasp_probabilities, informed_direction


# CEM's floor on the refitted per-axis std (m per step), so that the elites never collapse the search to
# one sequence while iterations remain; never above the initial std (plan.init_std_m).
MIN_STD_M = 0.002
# The simulator's table top (world z-up, table at z = 0): the floor of the plan stage's trials; the
# service plans in the robot base frame with deploy.floor_m instead.
TABLE_TOP_M = 0.0


@dataclass(frozen=True)
class PlannerConfig:
    """One planner's settings (no defaults: planner_config builds it from the plan and simulate params)."""

    method: str  # cem | mppi
    iterations: int
    samples: int
    horizon: int
    init_std_m: float
    min_std_m: float
    elites: int
    mppi_lambda: float
    tau: float
    top_k: int
    action_max_m: float
    floor_m: float
    weights: CostWeights

    def __post_init__(self):  # the service's budgets replace samples and elites after validation
        if self.method not in ("cem", "mppi"):
            raise ValueError(f"method = {self.method!r}: must be cem or mppi")
        if not 1 <= self.elites <= self.samples:
            raise ValueError(f"elites = {self.elites}: must be in [1, samples = {self.samples}]")


def planner_config(pp, sim, *, spread_weight: float, floor_m: float) -> PlannerConfig:
    """The planner of the plan params (pp), the action bound of the simulate params (sim), the spread cost's
    weight (0: plain planning) and the table height floor_m (TABLE_TOP_M in simulation)."""
    own = {f.name: getattr(pp, f.name) for f in fields(PlannerConfig) if f.name in type(pp).model_fields}
    return PlannerConfig(**own, min_std_m=min(pp.init_std_m, MIN_STD_M),
                         action_max_m=sim.action_max_m, floor_m=floor_m,
                         weights=CostWeights(mse=pp.cost_mse, chamfer=pp.cost_chamfer, smoothness=pp.cost_smoothness,
                                             spread=spread_weight))


@dataclass
class Plan:
    grasp: int
    actions: np.ndarray  # (T, 3) m
    cost: float
    predicted: np.ndarray  # (T, V, 3) m, mean over samples of the best sequence
    costs_per_iteration: list
    hold: bool  # the best sequence is the hold (all zeros): no candidate was predicted to beat staying


def clip_actions(actions: np.ndarray, start: np.ndarray, max_step_m: float, floor_m: float) -> np.ndarray:
    """Each step's displacement to at most max_step_m, and the path of the grasped point above floor_m."""
    a = np.array(actions, dtype=np.float64)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    a = a * np.minimum(1.0, max_step_m / np.maximum(n, 1e-12))
    z = start[2] + np.cumsum(a[..., 2], axis=-1)
    low = np.maximum.accumulate(np.maximum(floor_m - z, 0.0), axis=-1)  # lift the path just enough
    a[..., 2] += np.diff(np.concatenate([np.zeros(a.shape[:-2] + (1,)), low], axis=-1), axis=-1)
    # Lifting may lengthen a step: shorten its horizontal part to stay within the bound.
    over = np.linalg.norm(a, axis=-1) > max_step_m
    if over.any():
        z_ok = np.clip(a[..., 2], -max_step_m, max_step_m)
        room = np.sqrt(np.maximum(max_step_m ** 2 - z_ok ** 2, 0.0))
        flat = np.linalg.norm(a[..., :2], axis=-1)
        scale = np.where(over, np.minimum(1.0, room / np.maximum(flat, 1e-12)), 1.0)
        a[..., :2] *= scale[..., None]
        a[..., 2] = np.where(over, z_ok, a[..., 2])
    return a


class Planner:
    """dynamics(histories (N,H,V,3), grasp (N,T), actions (N,T,3)) -> (S,N,T,V,3); see uniclothdiff.models.rollouts."""

    def __init__(self, dynamics, config: PlannerConfig, n_vertices: int):
        self.dynamics, self.cfg, self.n_vertices = dynamics, config, n_vertices

    def plan(self, history: np.ndarray, goal, rng: np.random.Generator, grasp: int | None = None) -> Plan:
        """Best action sequence from the estimated history (H, V, 3) towards goal (V, 3)."""
        c = self.cfg
        goal = check_goal(goal, self.n_vertices)
        current = np.asarray(history[-1], dtype=np.float64)
        if grasp is None:
            grasp = int(rng.choice(self.n_vertices, p=grasp_probabilities(current, goal, c.tau)))
        gap = np.linalg.norm(goal[grasp] - current[grasp])
        mu = np.tile(informed_direction(current, goal, grasp, c.top_k) * min(gap / c.horizon, c.action_max_m),
                     (c.horizon, 1))
        std = np.full((c.horizon, 3), c.init_std_m)
        hist = np.repeat(np.asarray(history, dtype=np.float32)[None], c.samples, axis=0)
        grasps = np.full((c.samples, c.horizon), grasp, dtype=np.int64)
        best, best_cost, trace = None, np.inf, []
        for _ in range(c.iterations):
            acts = clip_actions(mu + std * rng.standard_normal((c.samples, c.horizon, 3)), current[grasp],
                                c.action_max_m, c.floor_m)
            acts[0] = 0.0  # the hold, unclipped (staying is always allowed); first, so it wins a tie
            acts[1] = clip_actions(mu, current[grasp], c.action_max_m, c.floor_m)  # keep the current mean
            pred = self.dynamics(hist, grasps, acts)
            cost = plan_costs(pred[:, :, -1], goal, acts, c.weights)
            cost = np.where(np.isfinite(cost), cost, np.inf)  # a diverged prediction never wins
            k = int(np.argmin(cost))
            trace.append(float(cost[k]))
            if best is None or cost[k] < best_cost:
                best_cost, best = float(cost[k]), (acts[k].copy(), pred[:, k].mean(axis=0), k == 0)
            if c.method == "cem":
                elite = acts[np.argsort(cost)[:c.elites]]
                mu, std = elite.mean(axis=0), np.maximum(elite.std(axis=0), c.min_std_m)
            elif np.isfinite(cost).any():
                w = np.exp(-(cost - cost.min()) / c.mppi_lambda)
                w /= w.sum()
                mu = np.einsum("n,ntd->td", w, acts)
        return Plan(grasp, best[0], best_cost, best[1], trace, best[2])
