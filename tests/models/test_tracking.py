"""Estimates tracked from frame to frame (dpm.track_steps): the sampler's warm start and the sequences built on it."""
import numpy as np
import pytest
import torch

from test_diffusion import DIM, MU, S, expected_sample_std, gaussian_oracle
from uniclothdiff.assets import build_template
from uniclothdiff.config import NetParams, SquareSpec
from uniclothdiff.data.datasets import PerceptionStats
from uniclothdiff.models.diffusion import NoiseSchedule, ddim_sample, ddim_timesteps, warm_start
from uniclothdiff.models.networks import PerceptionNet, build_preset_net
from uniclothdiff.models.predictors import Diffusion, PerceptionPredictor, estimate, estimates, sequence_estimates


def _warm(sched, guess, last, seed=0):
    g = torch.Generator().manual_seed(seed)
    x_t = warm_start(sched, guess, 10, last, g)
    return ddim_sample(gaussian_oracle(sched), sched, guess.shape, steps=10, eta=1.0, generator=g, x_T=x_t, last=last)


def test_a_warm_start_keeps_the_data_distribution_and_stays_near_its_guess():
    """Guesses drawn from the data: warm-started samples are still the data's (mean, and the spread the
    coarse sampler gives from that start), and the fewer steps they run, the closer they stay to their
    guess than independent samples are."""
    sched = NoiseSchedule()
    n = 4000
    guess = MU + S * torch.randn(n, DIM, generator=torch.Generator().manual_seed(7))
    moved = {}
    for last in (1, 2, 3):
        x = _warm(sched, guess, last)
        ts = ddim_timesteps(sched.steps, 10)[-last:]
        a = sched.alphas_cumprod[ts[0]].item()
        expected = expected_sample_std(sched, ts, 1.0, start_var=a * S ** 2 + 1 - a)
        assert torch.allclose(x.mean(0), MU, atol=0.05)
        assert torch.allclose(x.std(0), torch.full((DIM,), expected), rtol=0.06)
        moved[last] = float(((x - guess) ** 2).sum(1).mean())
    fresh = ddim_sample(gaussian_oracle(sched), sched, (n, DIM), steps=10, eta=1.0,
                        generator=torch.Generator().manual_seed(0))
    moved["independent"] = float(((fresh - guess) ** 2).sum(1).mean())
    spread = expected_sample_std(sched, ddim_timesteps(sched.steps, 10), 1.0)
    assert moved["independent"] == pytest.approx(DIM * (S ** 2 + spread ** 2), rel=0.1)  # independent of the guess
    assert moved[1] < 0.01 * moved[2] and moved[2] < 0.7 * moved[3] and moved[3] < 0.9 * moved["independent"]


def test_a_warm_start_needs_its_start_and_a_step_count_in_range():
    sched = NoiseSchedule(steps=100)
    x = torch.zeros(3, DIM)
    for last, x_t in ((0, x), (11, x), (3, None)):
        with pytest.raises(ValueError, match="last = "):
            ddim_sample(gaussian_oracle(sched), sched, x.shape, steps=10, x_T=x_t, last=last)


@pytest.fixture(scope="module")
def dpm():
    template = build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)
    torch.manual_seed(0)
    net = build_preset_net(PerceptionNet, "dpm", NetParams(preset="tiny", overrides={}), template)
    recipe = dict(steps=100, schedule="linear", prediction="eps", weighting="uniform", sample_steps=10, eta=1.0)
    return PerceptionPredictor(net, Diffusion(**recipe), PerceptionStats(0.05))


def _clouds(e=3, f=4, p=64):
    return np.random.default_rng(0).normal(0, 0.05, (e, f, p, 3)).astype(np.float32)


def test_untracked_sequences_are_the_estimates_of_their_clouds_in_order(dpm):
    clouds = _clouds()
    seq = sequence_estimates(dpm, clouds, seed=3, track_steps=0)
    flat = estimates(dpm, clouds.reshape(-1, *clouds.shape[2:]), samples=1, seed=3)[0]
    assert seq.shape == (3, 4, flat.shape[1], 3)
    np.testing.assert_array_equal(seq.reshape(flat.shape), flat)


def test_tracked_estimates_of_a_still_garment_change_less_from_frame_to_frame(dpm):
    """The same cloud every frame: independent estimates differ by their samples' spread; tracked ones
    keep most of the previous estimate, so the velocity a dynamics model reads from them is smaller."""
    clouds = np.repeat(_clouds(f=1), 4, axis=1)
    step = {k: float(np.mean(np.sum(np.diff(sequence_estimates(dpm, clouds, seed=1, track_steps=k), axis=1) ** 2,
                                    axis=-1))) for k in (0, 2)}
    assert step[2] < 0.5 * step[0]
    tracked = sequence_estimates(dpm, clouds, seed=1, track_steps=2)
    np.testing.assert_array_equal(tracked, sequence_estimates(dpm, clouds, seed=1, track_steps=2))  # seeded
    np.testing.assert_array_equal(tracked[:, 0], sequence_estimates(dpm, clouds[:, :1], seed=1, track_steps=0)[:, 0])


def test_one_estimate_tracks_its_guess_only_when_asked(dpm):
    cloud = _clouds(1, 1)[0, 0]
    alone = estimate(dpm, cloud, seed=5)
    guess = alone + 0.01
    np.testing.assert_array_equal(estimate(dpm, cloud, seed=5, guess=guess, track_steps=0), alone)
    tracked = estimate(dpm, cloud, seed=5, guess=guess, track_steps=2)
    assert np.mean(np.sum((tracked - guess) ** 2, -1)) < np.mean(np.sum((alone - guess) ** 2, -1))
