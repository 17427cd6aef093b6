"""Simulated tasks: landmarks on the templates, scripted moves within the action bound, reachable goals."""
import numpy as np
import pytest

from uniclothdiff.planning.tasks import TASKS, arc_actions, execute_task, landmarks, task_moves
from uniclothdiff.sim.episodes import _new_scene, rejection_reason


def test_square_landmarks_are_its_corners(cloth_template):
    m = landmarks(cloth_template)
    v = cloth_template.vertices
    for name, sx, sy in (("corner_ll", -1, -1), ("corner_ur", 1, 1), ("corner_lr", 1, -1), ("corner_ul", -1, 1)):
        assert np.sign(v[m[name], 0]) == sx and np.sign(v[m[name], 1]) == sy
        assert abs(v[m[name], 0]) == pytest.approx(np.abs(v[:, 0]).max())


def test_shirt_landmarks_sit_on_the_front_layer_where_they_should(tshirt_template):
    m = landmarks(tshirt_template)
    v, layer = tshirt_template.vertices, tshirt_template.layer
    assert all(layer[m[k]] == 1 for k in ("sleeve_left", "hem_left", "shoulder_right", "centre"))
    assert v[m["sleeve_left"], 0] == v[layer == 1, 0].min() and v[m["sleeve_right"], 0] == v[layer == 1, 0].max()
    assert v[m["hem_left"], 1] < v[m["shoulder_left"], 1] and v[m["hem_left"], 0] < 0 < v[m["hem_right"], 0]


def test_arc_actions_reach_the_target_within_the_step_bound():
    start, target = np.array([0.0, 0.0, 0.01]), np.array([0.2, -0.1, 0.02])
    a = arc_actions(start, target, 0.1, 0.05)
    np.testing.assert_allclose(start + a.sum(axis=0), target, atol=1e-12)
    assert np.linalg.norm(a, axis=1).max() <= 0.05 + 1e-12
    assert (start + np.cumsum(a, axis=0))[:, 2].max() > 0.09  # the arc lifts


@pytest.mark.parametrize("task", sorted(set(TASKS["square"]) | set(TASKS["shirt"])))
def test_every_task_makes_a_valid_goal_different_from_the_start(task, tshirt_template, cloth_template, sim_params):
    template = tshirt_template if task == "sleeves_in" else cloth_template
    sim = sim_params.model_copy(update={"obstacle_probability": 0.0})
    scene = _new_scene(template, sim, np.random.default_rng(0))
    scene.settle(0.2)
    x0 = scene.x.copy()
    assert len(task_moves(task, template, x0)) >= 1
    used = execute_task(scene, task, template, sim.action_max_m, sim.substeps, settle_s=0.2)
    # Valid: finite, no crossing, nothing inside the table. The sleeves-in fold of the two-layer shirt
    # settles with impact zones at the seams that leave up to ~13% stretch (known, see the issue 13
    # note), so its stretch is held to 15% here instead of the simulate stage's 10%.
    assert used >= 1 and rejection_reason(scene, 0.15 if task == "sleeves_in" else sim.max_strain) is None
    assert np.linalg.norm(scene.x - x0, axis=1).max() > 0.03


def test_an_unknown_task_is_a_one_line_error(cloth_template):
    with pytest.raises(ValueError, match="task = 'juggle': not one of"):
        task_moves("juggle", cloth_template, cloth_template.vertices)


def test_a_trial_goal_is_simulated_once_and_is_the_same_as_a_fresh_run(cloth_template, sim_params, monkeypatch):
    from uniclothdiff.planning import trials
    from uniclothdiff.planning.trials import TrialSpec, trial_goal

    sim = sim_params.model_copy(update={"obstacle_probability": 0.0})
    spec = TrialSpec("rotate", 0, "self", "ddm", "dpm")
    monkeypatch.setattr(trials, "_GOALS", {})
    first = trial_goal(spec, "cloth", cloth_template, sim, 0)
    calls, real = [], trials.execute_task
    monkeypatch.setattr(trials, "execute_task", lambda *a, **k: calls.append(a) or 0)
    variant = TrialSpec("rotate", 0, "external", "gnn", "transformer", "hand")  # another variant of the trial
    again = trial_goal(variant, "cloth", cloth_template, sim, 0)
    assert not calls  # served from the worker's cache
    np.testing.assert_array_equal(first[0], again[0])
    assert first[1:] == again[1:]
    again[0][:] = 0.0  # a caller may write into its goal: the cache keeps its own copy
    assert np.abs(trial_goal(spec, "cloth", cloth_template, sim, 0)[0]).max() > 0
    monkeypatch.setattr(trials, "execute_task", real)
    monkeypatch.setattr(trials, "_GOALS", {})  # a fresh simulation of the same trial: the same arrays
    fresh = trial_goal(spec, "cloth", cloth_template, sim, 0)
    np.testing.assert_array_equal(first[0], fresh[0])
    other = trial_goal(TrialSpec("rotate", 1, "self", "ddm", "dpm"), "cloth", cloth_template, sim, 0)
    assert not np.array_equal(first[0], other[0])  # another trial index: another goal
