"""The MPC planner: informed grasp and direction, action bounds, bad goals, and a solved one-step pull."""
import numpy as np
import pytest

from uniclothdiff.assets import build_template
from uniclothdiff.config import SquareSpec
from uniclothdiff.metrics import emd_mm
from uniclothdiff.planning.costs import CostWeights
from uniclothdiff.planning.informed import check_goal, grasp_probabilities, informed_direction, keeps_grasp
from uniclothdiff.planning.planner import Planner, PlannerConfig, clip_actions
from uniclothdiff.baselines.analytical import AnalyticalDynamics
from uniclothdiff.sim.episodes import _new_scene


@pytest.fixture(scope="module")
def template():
    return build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)


def test_the_grasp_distribution_concentrates_on_the_most_displaced_vertex_as_tau_goes_to_zero():
    rng = np.random.default_rng(0)
    current = rng.normal(0, 0.05, (30, 3))
    goal = current + rng.normal(0, 0.01, (30, 3))
    goal[7] += 0.05
    worst = int(np.argmax(np.linalg.norm(goal - current, axis=1)))
    p_warm, p_cold = grasp_probabilities(current, goal, 1.0), grasp_probabilities(current, goal, 1e-4)
    assert p_warm.sum() == pytest.approx(1.0) and p_cold.sum() == pytest.approx(1.0)
    assert p_warm.max() < 0.1  # at the paper's tau = 1 (metres) the choice is nearly uniform
    assert p_cold[worst] > 0.999
    with pytest.raises(ValueError, match="tau"):
        grasp_probabilities(current, goal, 0.0)


def test_the_informed_direction_points_from_current_to_goal_for_a_translated_goal():
    rng = np.random.default_rng(1)
    current = rng.uniform(-0.1, 0.1, (40, 3))
    shift = np.array([0.03, -0.04, 0.0])
    d = informed_direction(current, current + shift, grasp=3, k=10)
    np.testing.assert_allclose(d, shift / np.linalg.norm(shift), atol=1e-12)
    assert np.all(informed_direction(current, current, 3, 10) == 0)


def test_bad_goals_are_one_line_errors():
    with pytest.raises(ValueError, match=r"goal: shape \(5, 3\), expected \(6, 3\)"):
        check_goal(np.zeros((5, 3)), 6)
    bad = np.zeros((6, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="goal: 1 vertices are not finite"):
        check_goal(bad, 6)


def test_actions_are_clipped_to_the_step_bound_and_keep_the_grasped_point_above_the_table():
    a = np.array([[[0.1, 0.0, 0.0], [0.0, 0.0, -0.03], [0.0, 0.0, -0.03]]])
    out = clip_actions(a, np.array([0.0, 0.0, 0.02]), max_step_m=0.05, floor_m=0.0)
    assert np.linalg.norm(out[0, 0]) == pytest.approx(0.05)
    z = 0.02 + np.cumsum(out[0, :, 2])
    assert np.all(z >= -1e-12) and z[1] == pytest.approx(0.0)


@pytest.mark.parametrize("method", ["cem", "mppi"])
def test_with_the_simulator_as_model_and_the_true_state_the_planner_solves_a_one_step_pull(template, sim_params,
                                                                                          method):
    sim = sim_params.model_copy(update={"obstacle_probability": 0.0, "self_collision": False})
    scene = _new_scene(template, sim, np.random.default_rng(0))
    scene.settle(0.2)
    start, geometry = scene.x.copy(), scene.world.geometry()
    corner = int(np.argmin(start[:, 0] + start[:, 1]))
    scene.apply_action(corner, np.array([-0.04, -0.02, 0.0]), sim.substeps)
    goal = scene.x.copy()
    model = AnalyticalDynamics(template, sim, geometry)
    cfg = PlannerConfig(method, iterations=3, samples=8, horizon=1, init_std_m=0.01, min_std_m=0.002, elites=3,
                        mppi_lambda=1e-3, tau=1e-3, top_k=10, action_max_m=sim.action_max_m, floor_m=0.0,
                        weights=CostWeights(mse=1.0, chamfer=1.0, smoothness=0.0, spread=0.0))
    plan = Planner(model, cfg, template.n_vertices).plan(np.stack([start, start]), goal, np.random.default_rng(0))
    moved = np.linalg.norm(goal - start, axis=1)
    assert moved[plan.grasp] >= 0.9 * moved.max()  # tau -> 0: (one of) the most displaced vertices
    assert plan.costs_per_iteration[-1] <= plan.costs_per_iteration[0]
    executed = model(np.stack([start, start])[None], np.array([[plan.grasp]]), plan.actions[None])[0, 0, -1]
    before, after = emd_mm(start, goal), emd_mm(executed, goal)
    assert after < 0.25 * before and after < 5.0, (before, after)


def test_the_held_vertex_is_kept_until_it_is_near_its_goal():
    current = np.zeros((4, 3))
    goal = current.copy()
    goal[2] = [0.05, 0.0, 0.0]
    assert keeps_grasp(2, current, goal, 0.02)  # 5 cm to go
    assert not keeps_grasp(2, current, goal, 0.06)  # close enough: regrasp
    assert not keeps_grasp(-1, current, goal, 0.0) and not keeps_grasp(None, current, goal, 0.0)


def test_the_planner_is_the_plan_params_word_for_word(sim_params):
    from helpers import default_params_dict

    from uniclothdiff.config import parse_params
    from uniclothdiff.planning.planner import MIN_STD_M, planner_config

    params = parse_params(default_params_dict())
    pp = params.plan
    cfg = planner_config(pp, params.simulate, spread_weight=0.5, floor_m=0.1)
    assert (cfg.method, cfg.iterations, cfg.samples, cfg.horizon, cfg.elites, cfg.top_k) == (
        pp.method, pp.iterations, pp.samples, pp.horizon, pp.elites, pp.top_k)
    assert (cfg.init_std_m, cfg.mppi_lambda, cfg.tau) == (pp.init_std_m, pp.mppi_lambda, pp.tau)  # tau 0.01, not 1
    assert cfg.min_std_m == min(pp.init_std_m, MIN_STD_M) and cfg.action_max_m == params.simulate.action_max_m
    assert cfg.floor_m == 0.1
    assert cfg.weights == CostWeights(mse=pp.cost_mse, chamfer=pp.cost_chamfer, smoothness=pp.cost_smoothness,
                                      spread=0.5)
