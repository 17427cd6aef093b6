"""Evaluation tables: held-out cases, per-step scores, CIs, ratios and the perception rows."""
import numpy as np
import pytest
import torch

from uniclothdiff.data.episodes import Episode
from uniclothdiff.data.observations import Observation
from uniclothdiff.data.cases import make_cases
from uniclothdiff.evaluation.dynamics import dynamics_table
from uniclothdiff.evaluation.perception import perception_table
from uniclothdiff.evaluation.stage import _curves_csv, perceived_histories
from uniclothdiff.models.rollouts import constant_velocity, no_motion

V = 12


def _episode(index, steps, seed=0):
    rng = np.random.default_rng(seed + index)
    pos = np.cumsum(rng.normal(0, 0.01, (steps + 1, V, 3)), axis=0).astype(np.float32)
    return Episode(pos, rng.normal(0, 0.02, (steps, 3)).astype(np.float32), np.zeros(steps, np.int64),
                   pos[:, 0].copy(), np.zeros((steps + 1, 1, 11)), "cloth", 0, index, "directional", "test")


def test_cases_share_the_start_frame_and_a_horizon_capped_by_the_shortest_episode():
    eps = [_episode(0, 10), _episode(1, 6), _episode(2, 12)]
    cases, h = make_cases(eps, history=3, horizon=15)
    assert h == 6 - 2 and all(c.start == 2 and c.horizon == h for c in cases)
    c = cases[1]
    np.testing.assert_array_equal(c.truth, eps[1].positions[3:7])
    np.testing.assert_array_equal(c.actions, eps[1].actions[2:6])
    assert make_cases(eps, history=3, horizon=2)[1] == 2


def test_cases_refuse_empty_or_too_short_episode_sets():
    with pytest.raises(ValueError, match="no held-out episodes"):
        make_cases([], 3, 5)
    with pytest.raises(ValueError, match="steps_min"):
        make_cases([_episode(0, 2)], 3, 5)


def test_perfect_rollouts_score_zero_and_no_motion_matches_a_hand_computation():
    eps = [_episode(k, 5) for k in range(4)]
    cases, h = make_cases(eps, 2, 4)
    truth = np.stack([c.truth for c in cases])
    hist = np.stack([e.positions[:2] for e in eps])
    still = no_motion(hist, None, np.stack([c.actions for c in cases]))
    samples = np.stack([truth + d for d in (0.001, -0.001, 0.0)])  # three samples whose mean is the truth
    table, curves = dynamics_table({"oracle": truth[None], "no_motion": still, "sampled": samples}, cases,
                                   emd_points=64, reference="no_motion")
    for m in ("mse_mm2", "cd_mm", "emd_mm"):
        assert table["methods"]["oracle"][m]["mean"] == pytest.approx(0.0, abs=1e-9)
    expect = np.mean([np.mean(np.sum((c.truth - c.episode.positions[1]) ** 2, -1)) for c in cases]) * 1e6
    assert table["methods"]["no_motion"]["mse_mm2"]["mean"] == pytest.approx(expect, rel=1e-6)
    assert table["methods"]["no_motion"]["mse_mm2"]["n"] == 4 and table["horizon"] == h
    assert len(curves["no_motion"]["mse_mm2"]) == h
    u = table["uncertainty"]["sampled"]
    assert u["samples"] == 3 and u["sample_mean_mse_mm2"] == pytest.approx(0.0, abs=1e-9)
    # A sampled method's row scores its first sample; its _mean row scores the mean of its samples.
    assert table["methods"]["sampled"]["mse_mm2"]["mean"] == pytest.approx(3.0, rel=1e-5)  # 1 mm on 3 axes
    assert table["methods"]["sampled_mean"]["mse_mm2"]["mean"] == pytest.approx(0.0, abs=1e-6)
    assert "oracle_mean" not in table["methods"]
    assert "oracle" not in table["uncertainty"]
    ratios = table["ratios"]
    assert ratios["oracle_over_no_motion"]["ratio"] == pytest.approx(0.0, abs=1e-9)
    assert ratios["oracle_over_no_motion"]["ci95_hi"] == pytest.approx(0.0, abs=1e-9)
    s = ratios["sampled_over_no_motion"]  # 3 mm² on every case over no motion's per-case MSE
    assert s["ratio"] == pytest.approx(3.0 / expect, rel=1e-5) and s["n"] == 4
    assert s["ci95_lo"] <= s["ratio"] <= s["ci95_hi"]
    assert set(ratios) == {"oracle_over_no_motion", "sampled_over_no_motion", "sampled_mean_over_no_motion"}
    csv = _curves_csv(curves).splitlines()
    assert csv[0].split(",")[:3] == ["step", "oracle_mse_mm2", "oracle_mse_mm2_ci95"] and len(csv) == 1 + h


def test_constant_velocity_continues_the_last_displacement():
    hist = np.zeros((1, 3, 2, 3))
    hist[0, 1, :, 0], hist[0, 2, :, 0] = 0.01, 0.03  # the last step moved 2 cm in x
    out = constant_velocity(hist, None, np.zeros((1, 4, 3)))
    assert out.shape == (1, 1, 4, 2, 3)
    np.testing.assert_allclose(out[0, 0, :, 0, 0], [0.05, 0.07, 0.09, 0.11])
    np.testing.assert_allclose(out[..., 1:], 0.0)


class _Shifted:
    """A perception 'model' that returns the ground truth shifted by a fixed offset."""

    variant, stochastic = "regression", False

    def __init__(self, lookup, shift):
        self.lookup, self.shift = lookup, shift

    def predict(self, points, samples=1, generator=None):
        return torch.from_numpy(np.stack([self.lookup[p.numpy().tobytes()] for p in points]) + self.shift)[None]


def _observation(index, rng, source="perception", frame=-1):
    pos = rng.uniform(-0.1, 0.1, (V, 3)).astype(np.float32)
    pts = (pos[rng.integers(0, V, 40)] + rng.normal(0, 1e-3, (40, 3))).astype(np.float32)
    nan = np.full(6, np.nan)
    return Observation(pts, pos, "self", nan, np.eye(4)[None], np.eye(4)[None], 1.0, "cloth", source, index, frame,
                       "test", 0)


def test_perception_rows_score_the_offset_of_a_shifted_estimate():
    rng = np.random.default_rng(0)
    obs = [_observation(k, rng) for k in range(5)]
    lookup = {o.points.tobytes(): o.positions for o in obs}
    shift = np.array([0.003, 0.0, 0.004], np.float32)  # 5 mm
    table = perception_table({"oracle": _Shifted(lookup, 0.0), "shifted": _Shifted(lookup, shift)}, obs,
                             emd_points=64, samples=4, reference="shifted")
    r = table["ratios"]["oracle_over_shifted"]
    assert r["ratio"] == pytest.approx(0.0, abs=1e-6) and r["n"] == 5 and list(table["ratios"]) == ["oracle_over_shifted"]
    assert table["methods"]["oracle"]["mse_mm2"]["mean"] == pytest.approx(0.0, abs=1e-6)
    assert table["methods"]["shifted"]["mse_mm2"]["mean"] == pytest.approx(25.0, rel=1e-4)
    assert table["methods"]["shifted"]["emd_mm"]["mean"] == pytest.approx(5.0, rel=1e-4)
    assert table["test_items"] == 5 and "real_world" not in table  # no captures: nothing measured, no text
    real = perception_table({"oracle": _Shifted(lookup, 0.0)}, obs, 64, 1, captures=obs[:2])["real_world"]
    assert real["oracle"]["cd_mm"]["n"] == 2 and real["oracle"]["cd_mm"]["mean"] > 0


def test_perceived_histories_need_the_fused_first_frames_of_every_case():
    rng = np.random.default_rng(1)
    eps = [_episode(k, 5) for k in range(2)]
    cases, _ = make_cases(eps, 2, 3)
    obs = [_observation(e.index, rng, "episode", f) for e in eps for f in range(2)]
    lookup = {o.points.tobytes(): o.positions for o in obs}
    est = perceived_histories(_Shifted(lookup, 0.0), obs, cases, seed=0, track_steps=0)
    assert est.shape == (2, 2, V, 3)
    np.testing.assert_allclose(est[1, 0], obs[2].positions)
    with pytest.raises(ValueError, match="dynamics_first_frames >= 2"):
        perceived_histories(_Shifted(lookup, 0.0), obs[:3], cases, seed=0, track_steps=0)


def test_scoring_many_items_on_every_core_gives_the_one_by_one_scores():
    from uniclothdiff.evaluation.scoring import METRICS, score, score_many

    rng = np.random.default_rng(3)
    truth = rng.normal(0, 0.1, (3, 4, 40, 3))
    pred = truth + rng.normal(0, 0.02, truth.shape)
    many = score_many(pred, truth, emd_points=32, seed=5)
    for m in METRICS:
        assert many[m].shape == (3, 4)
    for i in range(3):
        for j in range(4):
            one = score(pred[i, j], truth[i, j], 32, 5)
            assert all(many[m][i, j] == one[m] for m in METRICS)  # bit for bit, in item order


class _Damped:
    """A deterministic dynamics model: each vertex keeps half its last displacement (history 3, window 2)."""

    history, future, stochastic = 3, 2, False

    def rollout(self, hist, grasp, actions, commit=None, samples=1, generator=None, **_):
        frames = list(hist.unbind(1))
        out = []
        for _t in range(actions.shape[1]):
            frames.append(frames[-1] + 0.5 * (frames[-1] - frames[-2]) + 0.1 * actions[:, _t][:, None])
            out.append(frames[-1])
        return torch.stack(out, dim=1)[None]


def test_the_dynamics_validation_is_the_evaluate_stages_protocol_on_its_episodes():
    """kinds/perceived.rollout_validation on validation episodes gives the evaluate stage's mse_mm2 row for the
    same episodes as held-out cases, from the true and from perceived histories, with no motion beside it."""
    from uniclothdiff.kinds.perceived import rollout_validation
    from uniclothdiff.models.rollouts import LearnedDynamics

    eps = [_episode(k, 9 + k % 3, seed=5) for k in range(5)]
    perceived = np.stack([e.positions[:3] for e in eps]) + np.random.default_rng(2).normal(0, 0.01, (5, 3, V, 3))
    val = rollout_validation(_Damped(), eps, perceived.astype(np.float32), horizon=8, commit=2, seed=0)
    cases, h = make_cases(eps, 3, 8)
    assert val["horizon"] == h == 7 and val["episodes"] == 5  # the shortest episode has 9 steps, from frame 2
    grasp, actions = np.stack([c.grasp for c in cases]), np.stack([c.actions for c in cases])
    for name, hist in (("gt", np.stack([c.episode.positions[:3] for c in cases])), ("perceived", perceived)):
        rollouts = {"model": LearnedDynamics(_Damped(), 1, 2, 0)(hist, grasp, actions),
                    "no_motion": no_motion(hist, grasp, actions)}
        table, _ = dynamics_table(rollouts, cases, emd_points=16)
        assert val[f"{name}_mse_m2"] * 1e6 == pytest.approx(table["methods"]["model"]["mse_mm2"]["mean"], rel=1e-6)
        assert val[f"{name}_no_motion_mse_m2"] * 1e6 == pytest.approx(
            table["methods"]["no_motion"]["mse_mm2"]["mean"], rel=1e-6)
    assert val["perceived_mse_m2"] > val["gt_mse_m2"]


def test_the_validation_rolls_out_over_the_tests_horizon_and_selects_on_the_mean_of_its_histories():
    """The train stages validate at the test's horizon (evaluate.horizon capped by the shortest test episode,
    kinds/perceived.evaluated_horizon), not at the validation episodes' own cap; mse_m2, the score a train
    stage keeps its best checkpoint by, is the mean over the true and perceived histories."""
    from uniclothdiff.kinds.perceived import evaluated_horizon, rollout_validation

    val_eps = [_episode(k, 14, seed=5) for k in range(3)]
    test_eps = [_episode(10 + k, 7 + k, seed=6) for k in range(3)]
    h = evaluated_horizon(test_eps, 3, 15)
    assert h == 5 == make_cases(test_eps, 3, 15)[1]  # the shortest test episode has 7 steps, from frame 2
    assert evaluated_horizon(test_eps, 3, 4) == 4 and evaluated_horizon([], 3, 15) == 15
    perceived = np.stack([e.positions[:3] for e in val_eps]) + 0.01
    val = rollout_validation(_Damped(), val_eps, perceived.astype(np.float32), h, None, seed=0)
    assert val["horizon"] == 5 and val["episodes"] == 3
    assert val["mse_m2"] == pytest.approx((val["gt_mse_m2"] + val["perceived_mse_m2"]) / 2, rel=1e-12)
    gt_only = rollout_validation(_Damped(), val_eps, None, h, None, seed=0)
    assert gt_only["mse_m2"] == gt_only["gt_mse_m2"] and "perceived_mse_m2" not in gt_only
    assert rollout_validation(_Damped(), [_episode(0, 2)], None, h, None, seed=0) == {}
