"""Stopping and staying (issue 40): the hold candidate, a trial that ends at its goal (by its estimate) or stalls, the paired
final-EMD differences and the walked-away count of the plan stage."""
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import tiny_params_dict
from uniclothdiff.config import parse_params
from uniclothdiff.metrics import emd_mm
from uniclothdiff.planning import trials
from uniclothdiff.planning.costs import CostWeights
from uniclothdiff.planning.planner import Planner, PlannerConfig

GRID = np.stack(np.meshgrid(np.linspace(0, 0.1, 4), np.linspace(0, 0.1, 4), [0.0]), -1).reshape(-1, 3)


class Lift:
    """Toy dynamics where any move lifts the whole cloth by the path length moved: staying is always best."""

    history = 1

    def __call__(self, hist, grasp, actions):
        path = np.cumsum(np.linalg.norm(actions, axis=-1), axis=1)  # (N, T)
        return (hist[:, -1][:, None] + path[..., None, None] * np.array([0.0, 0.0, 1.0]))[None]


class Shift:
    """Toy dynamics where the whole cloth translates with the end effector."""

    history = 1

    def __call__(self, hist, grasp, actions):
        return (hist[:, -1][:, None] + np.cumsum(actions, axis=1)[:, :, None, :])[None]


def config(method="cem"):
    return PlannerConfig(method, iterations=3, samples=16, horizon=2, init_std_m=0.01, min_std_m=0.002, elites=4,
                         mppi_lambda=1e-3, tau=1e-3, top_k=10, action_max_m=0.03, floor_m=-1.0,
                         weights=CostWeights(mse=1.0, chamfer=1.0, smoothness=0.1, spread=0.0))


@pytest.mark.parametrize("method", ["cem", "mppi"])
def test_the_hold_keeps_a_reached_goal_reached_where_any_move_costs(method):
    goal = GRID + np.random.default_rng(0).normal(0, 0.002, GRID.shape) * [1, 1, 0]  # reached: mm off, in the plane
    model, planner, rng = Lift(), Planner(Lift(), config(method), len(GRID)), np.random.default_rng(1)
    x = GRID.copy()
    for _ in range(4):  # the toy as the world too: each replan's first action is executed
        plan = planner.plan(x[None], goal, rng)
        assert plan.hold and not plan.actions.any()
        x = model(x[None, None], np.array([[plan.grasp]]), plan.actions[None, :1])[0, 0, 0]
    assert emd_mm(x, goal) == pytest.approx(emd_mm(GRID, goal))


def test_a_planner_with_somewhere_better_to_go_does_not_hold():
    plan = Planner(Shift(), config(), len(GRID)).plan(GRID[None], GRID + [0.08, 0, 0], np.random.default_rng(0))
    assert not plan.hold and plan.actions[0, 0] > 0.02


class World:
    """The toy world of a toy model: its first action moves the cloth as the model predicts."""

    def __init__(self, model, x):
        self.model, self.x, self.grasp_vertex, self.grasped, self.moves = model, x.copy(), -1, None, 0
        self.world = SimpleNamespace(geometry=lambda: None)

    def move(self, d, substeps):
        self.x = self.model(self.x[None, None], np.zeros((1, 1), int), np.asarray(d)[None, None])[0, 0, 0]
        self.moves += bool(np.any(d))

    def apply_action(self, vertex, d, substeps):
        self.grasp_vertex, self.grasped = vertex, np.array([vertex])
        self.move(d, substeps)

    def release(self):
        self.grasp_vertex, self.grasped = -1, None


def run_toy(monkeypatch, model, goal, stall_replans=3, scripted=8, track_steps=0, looks=None):
    """run_trial on a toy model and world that the perception sees exactly (no simulator, no renderer);
    looks, a list, receives each estimate call's (guess, track_steps, estimate)."""
    params = parse_params(tiny_params_dict())
    params = params.model_copy(update={"plan": params.plan.model_copy(update={
        "stall_replans": stall_replans, "success_emd_mm": 45.0, "step_budget_factor": 2.0}),
        "dpm": params.dpm.model_copy(update={"track_steps": track_steps})})

    def estimate(perception, points, seed, guess=None, track_steps=0):
        if looks is not None:
            looks.append((None if guess is None else guess.copy(), track_steps, points.copy()))
        return points

    world = World(model, GRID)
    monkeypatch.setattr(trials, "trial_goal", lambda *a: (goal, scripted, False))
    monkeypatch.setattr(trials, "initial_scene", lambda *a: world)
    monkeypatch.setattr(trials, "observe", lambda rng, x, *a: {"points": x.copy()})
    monkeypatch.setattr(trials, "estimate", estimate)
    template = SimpleNamespace(n_vertices=len(GRID), faces=np.zeros((0, 3), int))
    spec = trials.TrialSpec("pull", 0, "self", "ddm", "dpm")
    return trials.run_trial(spec, "cloth", template, params, None, model, config()), world


def test_a_trial_whose_estimate_reaches_the_goal_ends_there_as_success(monkeypatch):
    r, _ = run_toy(monkeypatch, Shift(), GRID + [0.08, 0.0, 0.0])  # 80 mm away, 30 mm per action
    curve, k = r["emd_per_step_mm"], r["steps"]
    assert r["stop"] == "estimate" and r["success"] and 2 <= k < r["budget"] == 16
    assert curve[k] < 45.0 <= min(curve[:k]) and len(curve) == k + 1  # the first action at the goal is the last
    assert r["best_emd_mm"] == min(curve) and r["walked_away_mm"] == pytest.approx(0.0)


def test_a_trial_where_nothing_beats_staying_ends_as_a_stall_after_n_replans(monkeypatch):
    r, world = run_toy(monkeypatch, Lift(), GRID + [0.08, 0.0, 0.0], stall_replans=4)
    assert r["stop"] == "stall" and r["steps"] == 4 and not r["success"]
    assert world.moves == 0 and r["emd_per_step_mm"] == [pytest.approx(80.0)] * 5  # held: nothing moved


def test_every_estimate_after_the_first_is_tracked_from_the_one_before(monkeypatch):
    looks = []
    r, world = run_toy(monkeypatch, Shift(), GRID + [0.08, 0.0, 0.0], track_steps=1, looks=looks)
    assert len(looks) == r["steps"] + 1 >= 3 and looks[0][0] is None and {k for _, k, _ in looks} == {1}
    for (_, _, before), (guess, _, now) in zip(looks, looks[1:]):
        np.testing.assert_array_equal(guess, before)  # each guess is the estimate just before
        assert not np.array_equal(now, before)  # of a garment that moved since


def test_the_stop_reasons_come_in_order():
    pp = SimpleNamespace(success_emd_mm=45.0, stall_replans=3)
    assert trials.trial_stop(44.0, 3, 9, 9, pp) == "estimate"  # the estimate first, whatever else holds
    assert trials.trial_stop(50.0, 3, 9, 9, pp) == "stall"
    assert trials.trial_stop(50.0, 2, 9, 9, pp) == "budget"
    assert trials.trial_stop(50.0, 2, 8, 9, pp) is None


def test_stall_replans_out_of_range_is_a_one_line_error():
    d = tiny_params_dict()
    d["plan"]["stall_replans"] = 0
    with pytest.raises(Exception, match="stall_replans") as err:
        parse_params(d)
    assert "1" in str(err.value) and "\n" not in str(err.value)
