"""Analytical-simulator baseline: from a true state it replays the episode; from estimated frames it stays close."""
import numpy as np
import pytest

from uniclothdiff.assets import build_template
from uniclothdiff.baselines.analytical import finite_difference_velocity, obstacles_from_geometry, simulate_rollout
from uniclothdiff.config import SquareSpec
from uniclothdiff.sim.episodes import _new_scene
from uniclothdiff.sim.rigid import ObstacleSpec, RigidWorld
from uniclothdiff.sim.strategies import plan_actions

STEPS = 6


@pytest.fixture(scope="module")
def template():
    return build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)


@pytest.fixture
def sim(sim_params):
    return sim_params.model_copy(update={"obstacle_probability": 0.0})


@pytest.fixture
def episode(template, sim):
    """A ground-truth run: states, velocities and rigid geometry before and after each of STEPS actions."""
    rng = np.random.default_rng(0)
    scene = _new_scene(template, sim, rng)
    scene.settle(0.1)
    grasp, actions = plan_actions("directional", rng, scene.x, template.boundary, STEPS, sim.action_min_m,
                                  sim.action_max_m, sim.collision_thickness_m)
    x, v, geometry = [scene.x.copy()], [scene.v.copy()], [scene.world.geometry()]
    for t in range(STEPS):
        scene.apply_action(grasp[t], actions[t], sim.substeps)
        x.append(scene.x.copy())
        v.append(scene.v.copy())
        geometry.append(scene.world.geometry())
    assert len(geometry[0]) == 1  # the table only
    return {"x": np.stack(x), "v": np.stack(v), "geometry": geometry, "grasp": grasp, "actions": actions}


def test_from_the_settled_true_state_the_simulator_replays_the_episode(template, sim, episode):
    e = episode
    out = simulate_rollout(template, sim, e["x"][:1], e["grasp"], e["actions"], e["geometry"][0], velocity=e["v"][0])
    assert out.shape == (STEPS, template.n_vertices, 3) and out.dtype == np.float32
    assert np.abs(e["x"][1:] - e["x"][0]).max() > 0.05  # the actions really moved the cloth
    assert np.abs(out - e["x"][1:]).max() < 1e-5


def test_from_a_moving_true_state_the_simulator_replays_the_rest_of_the_episode(template, sim, episode):
    """Started mid-episode (cloth moving, end effector closed on the grasped vertex)."""
    e, s = episode, 2
    assert np.abs(e["v"][s]).max() > 0.1
    out = simulate_rollout(template, sim, e["x"][:s + 1], e["grasp"][s:], e["actions"][s:], e["geometry"][s],
                           velocity=e["v"][s])
    assert np.abs(out - e["x"][s + 1:]).max() < 1e-5


def test_a_finite_difference_velocity_stays_close_and_beats_starting_at_rest(template, sim, episode):
    e, s = episode, 2
    truth = e["x"][s + 1:]
    args = (e["grasp"][s:], e["actions"][s:], e["geometry"][s])
    fd = simulate_rollout(template, sim, e["x"][s - 1:s + 1], *args)
    rest = simulate_rollout(template, sim, e["x"][s:s + 1], *args)
    err_fd, err_rest = np.abs(fd - truth).max(), np.abs(rest - truth).max()
    assert err_fd < 0.02  # a loose bound: the true velocity is not the average over the last action
    assert err_fd < err_rest
    # The estimate is the last action's mean velocity.
    np.testing.assert_allclose(finite_difference_velocity(e["x"][s - 1:s + 1], sim),
                               (e["x"][s] - e["x"][s - 1]) / (sim.substeps * sim.dt_s))


def test_a_one_frame_history_starts_at_rest(template, sim, episode):
    e, s = episode, 2
    v = finite_difference_velocity(e["x"][s:s + 1], sim)
    assert v.shape == e["x"][s].shape and not v.any()
    args = (e["x"][s:s + 1], e["grasp"][s:], e["actions"][s:], e["geometry"][s])
    np.testing.assert_array_equal(simulate_rollout(template, sim, *args),
                                  simulate_rollout(template, sim, *args, velocity=np.zeros_like(e["x"][s])))


@pytest.mark.parametrize("yaw", [0.0, 0.7, -1.2, 2.5])
def test_obstacles_are_recovered_from_the_recorded_geometry(sim, yaw):
    specs = [ObstacleSpec((0.21, -0.13, 0.03), (0.02, 0.035, 0.03), yaw),
             ObstacleSpec((-0.3, 0.1, 0.025), (0.04, 0.02, 0.025), -yaw / 2)]
    geometry = RigidWorld(sim.dt_s, sim.table_half_size_m, specs, sim.friction).geometry()
    assert geometry.shape == (3, 11)
    got = obstacles_from_geometry(geometry)
    assert len(got) == 2
    for spec, obs in zip(specs, got):
        np.testing.assert_allclose(obs.position, spec.position, atol=1e-6)
        np.testing.assert_allclose(obs.half_size, spec.half_size, atol=1e-6)
        assert abs(np.angle(np.exp(1j * (obs.yaw_rad - spec.yaw_rad)))) < 1e-5
    assert obstacles_from_geometry(geometry[:1]) == []  # the table alone: no obstacle
