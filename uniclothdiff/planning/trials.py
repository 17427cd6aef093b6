"""Closed-loop manipulation trials in the simulator: observe -> estimate -> plan -> act, repeated.

A trial's initial state is a seeded flat drop on the table; its goal is made by running the
task's scripted moves from that same state (planning/tasks.py). Each step renders and fuses an
observation of the true state (the fuse stage's sensor model, with the trial's occlusion
setting), estimates the mesh with the perception model (tracked from its last estimate at
`dpm.track_steps`, as the perceived histories are made), replans from the last H estimates and
executes the first action; it keeps the held vertex until its estimate is within
`plan.regrasp_m` of its goal, then samples a new grasp. A replan that chose the hold (planner.py)
executes no move: the end effector stays, with whatever it holds.

Before each action the trial may end (trial_stop), on what the controller itself knows: "estimate"
when its estimate is within `plan.success_emd_mm` of the goal, "stall" after `plan.stall_replans`
replans in a row that chose the hold (no candidate was predicted to beat staying), "budget" when the
action budget is spent. Nothing ends a trial on the true state: success is judged on the *true*
final state (after release and settling), so a planner that walks off a reached goal fails.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import seeds
from ..metrics import emd_mm
from ..models.predictors import estimate
from ..perception.stage import observe
from ..sim.episodes import _new_scene
from .informed import keeps_grasp
from .planner import Planner
from .tasks import execute_task, task_moves



@dataclass(frozen=True)
class TrialSpec:
    task: str
    index: int
    occlusion: str  # self | external | combined
    dynamics: str  # ddm | transformer | gnn | analytical
    perception: str  # dpm | transformer
    embodiment: str = "gripper"
    spread_weight: float = 0.0


def trial_rng(seed: int, garment: str, spec: TrialSpec, stream: int) -> np.random.Generator:
    """Stream 0: the initial state (shared by every variant of the same task and index); 1: the loop."""
    return np.random.default_rng(seeds.planning(seed, garment, spec.task, spec.index, stream))


def initial_scene(template, sim, rng, embodiment: str):
    scene = _new_scene(template, sim.model_copy(update={"embodiment": embodiment}), rng)
    scene.settle(0.3)
    return scene


def trial_stop(estimate_emd_mm: float, holds: int, steps: int, budget: int, pp) -> str | None:
    """Why a trial ends before its next action (None: it goes on), the first that holds of: the controller's
    estimate reached the goal, the last `pp.stall_replans` replans chose the hold, the budget is spent."""
    if estimate_emd_mm < pp.success_emd_mm:
        return "estimate"
    if holds >= pp.stall_replans:
        return "stall"
    return "budget" if steps >= budget else None


_GOALS: dict = {}


def trial_goal(spec: TrialSpec, garment: str, template, sim, seed: int) -> tuple[np.ndarray, int, bool]:
    """The goal of a trial (the scripted task run from its initial state), the scripted step count and
    whether the task ends with a release. Every variant of a task and index shares it, so a worker
    simulates it once (the simulator is deterministic: the same arrays as running it again)."""
    key = (garment, spec.task, spec.index, seed, template.n_vertices,
           hash(np.asarray(template.vertices).tobytes()), sim.model_dump_json())
    if key not in _GOALS:
        goal_scene = initial_scene(template, sim, trial_rng(seed, garment, spec, 0), "gripper")
        releases = task_moves(spec.task, template, goal_scene.x)[-1].release
        scripted = execute_task(goal_scene, spec.task, template, sim.action_max_m, sim.substeps)
        _GOALS[key] = (goal_scene.x.copy(), scripted, releases)
        if len(_GOALS) > 64:
            _GOALS.pop(next(iter(_GOALS)))
    goal, scripted, releases = _GOALS[key]
    return goal.copy(), scripted, releases


def run_trial(spec: TrialSpec, garment: str, template, params, perception, dynamics, planner_config,
              record: bool = False) -> dict:
    """One closed-loop trial; returns the EMD per step (true state), why it stopped (trial_stop) after how many
    actions ("steps"), the best and the final EMD, how far it ended from its best ("walked_away_mm") and success.

    With record=True the result also has "record" (arrays): the goal; the true states before each
    action, after the last one and after the final release and settling (steps + 2); the estimates
    before each action and after the last (steps + 1); the grasped vertices; the executed actions.
    """
    pp, sim, seed = params.plan, params.simulate, params.seed
    goal, scripted, releases = trial_goal(spec, garment, template, sim, seed)
    scene = initial_scene(template, sim, trial_rng(seed, garment, spec, 0), spec.embodiment)
    budget = max(1, int(np.ceil(pp.step_budget_factor * scripted)))
    rng = trial_rng(seed, garment, spec, 1)
    planner = Planner(dynamics, planner_config, template.n_vertices)
    faces = np.asarray(template.faces)

    def look(guess=None) -> np.ndarray:
        """An estimate of the scene now, tracked from the last one (guess) at dpm.track_steps."""
        obs = observe(rng, scene.x, faces, scene.world.geometry(), params.fuse, spec.occlusion)
        return estimate(perception, obs["points"], int(rng.integers(2**31)), guess, params.dpm.track_steps)

    h = dynamics.history
    est = [look()] * h
    curve = [emd_mm(scene.x, goal, pp.emd_points)]
    states, grasps, actions = [scene.x.astype(np.float32)], [], []
    steps = holds = 0
    while not (stop := trial_stop(emd_mm(est[-1], goal, pp.emd_points), holds, steps, budget, pp)):
        if hasattr(dynamics, "rigid_geometry"):  # the analytical model sees the current rigid scene
            dynamics.rigid_geometry = scene.world.geometry()
        held = scene.grasp_vertex
        keep = keeps_grasp(held, est[-1], goal, pp.regrasp_m)
        plan = planner.plan(np.stack(est[-h:]), goal, rng, grasp=held if keep else None)
        holds = holds + 1 if plan.hold else 0
        if plan.hold:
            scene.move(np.zeros(3), sim.substeps)  # stay: no regrasp, the end effector keeps what it holds
        else:
            if scene.grasped is not None and scene.grasp_vertex != plan.grasp:
                scene.release()  # regrasp elsewhere
            scene.apply_action(plan.grasp, plan.actions[0], sim.substeps)
        steps += 1
        curve.append(emd_mm(scene.x, goal, pp.emd_points))
        est.append(look(est[-1]))
        if record:
            states.append(scene.x.astype(np.float32))
            grasps.append(plan.grasp)
            actions.append(plan.actions[0])
    if releases:
        scene.release()
        scene.settle(0.5)
    final = emd_mm(scene.x, goal, pp.emd_points)
    best = min(curve + [final])  # the closest the true state came to the goal, the final state included
    extra = {}
    if record:
        extra["record"] = {"goal": goal.astype(np.float32), "states": np.stack(states + [scene.x.astype(np.float32)]),
                           "estimates": np.stack(est[h - 1:]).astype(np.float32),
                           "grasp": np.array(grasps, dtype=np.int64),
                           "actions": np.array(actions, dtype=np.float32).reshape(-1, 3)}
    return {**extra, "task": spec.task, "index": spec.index, "occlusion": spec.occlusion, "dynamics": spec.dynamics,
            "perception": spec.perception, "embodiment": spec.embodiment, "spread_weight": spec.spread_weight,
            "steps": steps, "budget": budget, "scripted_steps": scripted, "stop": stop, "emd_per_step_mm": curve,
            "start_emd_mm": curve[0], "best_emd_mm": best, "final_emd_mm": final, "walked_away_mm": final - best,
            "success": bool(final < pp.success_emd_mm)}
