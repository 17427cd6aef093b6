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
    for last in (0, 11):  # refused before any noise is drawn
        with pytest.raises(ValueError, match=rf"last = {last}: must be in \[1, 10\]"):
            warm_start(sched, x, 10, last)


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
    """track_steps 0: the clouds estimated alone, in sequence then frame order (one generator over them)."""
    clouds = _clouds()
    seq = sequence_estimates(dpm, clouds, seed=3, track_steps=0)
    listed = np.stack([clouds[e, f] for e in range(3) for f in range(4)])
    flat = estimates(dpm, listed, samples=1, seed=3)[0]
    assert seq.shape == (3, 4, flat.shape[1], 3)
    for e in range(3):
        for f in range(4):
            np.testing.assert_array_equal(seq[e, f], flat[4 * e + f])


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
    """Away from the origin too: the guess is put in the cloud-centred frame the sampler works in."""
    cloud = _clouds(1, 1)[0, 0] + np.float32([0.3, 0.2, 0.1])
    alone = estimate(dpm, cloud, seed=5)
    guess = alone + 0.01
    np.testing.assert_array_equal(estimate(dpm, cloud, seed=5, guess=guess, track_steps=0), alone)
    tracked = estimate(dpm, cloud, seed=5, guess=guess, track_steps=2)
    near = np.mean(np.sum((tracked - guess) ** 2, -1))
    assert near < np.mean(np.sum((alone - guess) ** 2, -1))  # pulled towards the guess
    assert near < 1e-3 < 0.01 * np.sum(cloud.mean(0) ** 2)  # within 3 cm: no centroid lost or counted twice


def test_every_sample_of_every_cloud_starts_from_its_own_guess(dpm):
    """Several samples of a batch of clouds: sample s of cloud b is warm-started from guess b."""
    clouds = torch.from_numpy(_clouds(2, 1)[:, 0])
    alone = dpm.predict(clouds, samples=1, generator=torch.Generator().manual_seed(0))[0]
    guess = torch.stack([alone[0] + 0.02, alone[1] - 0.02])
    out = dpm.predict(clouds, samples=3, generator=torch.Generator().manual_seed(1), guess=guess, track_steps=2)
    assert out.shape == (3, 2, *alone.shape[1:])
    d = ((out[:, :, None] - guess[None, None]) ** 2).sum(-1).mean(-1)  # (sample, cloud, guess)
    assert (d[:, 0, 0] < d[:, 0, 1]).all() and (d[:, 1, 1] < d[:, 1, 0]).all()
