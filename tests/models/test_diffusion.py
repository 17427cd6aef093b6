"""Tests for the model-agnostic diffusion schedule, loss and DDPM/DDIM samplers."""
import pytest
import torch

from uniclothdiff.models.diffusion import (NoiseSchedule, ddim_sample, ddim_step, ddim_timesteps, ddpm_sample,
                                           ddpm_step, diffusion_loss)

DIM = 4
MU = torch.tensor([1.5, -0.5, 0.25, 2.0])
S = 0.3  # data std: x0 ~ N(MU, S^2 I)


@pytest.fixture(autouse=True, scope="module")
def single_thread():
    """Tiny tensors gain nothing from intra-op threads, and on a busy CPU thread hand-offs make the
    1000-step sampler loop ~20x slower."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)


def gaussian_oracle(schedule):
    """Exact E[eps | x_t] for x0 ~ N(MU, S^2 I): sqrt(1-a) (x_t - sqrt(a) MU) / (a S^2 + 1 - a)."""
    abar = schedule.alphas_cumprod

    def eps_fn(x_t, t):
        a = abar[t].to(x_t.dtype).unsqueeze(-1)
        return (1 - a).sqrt() * (x_t - a.sqrt() * MU.to(x_t.dtype)) / (a * S ** 2 + 1 - a)

    return eps_fn


def linear_eps_fn(seed=0):
    """An arbitrary fixed denoiser: a random linear map of x_t plus a t-dependent offset."""
    g = torch.Generator().manual_seed(seed)
    w, b = torch.randn(DIM, DIM, generator=g) * 0.3, torch.randn(DIM, generator=g)
    return lambda x_t, t: x_t @ w.T.to(x_t.dtype) + b.to(x_t.dtype) * (t.to(x_t.dtype) / 1000).unsqueeze(-1)


def expected_sample_std(schedule, timesteps, eta, start_var=1.0):
    """Exact output std of DDIM with the Gaussian oracle: each step is affine in x_t plus independent noise.

    Coarse deterministic DDIM shrinks the variance of narrow data (Cauchy-Schwarz), so the target is
    this recursion rather than S itself; it tends to S as the step count grows. start_var: the variance of
    x at the first timestep (1 for pure noise).
    """
    var = start_var
    for i, t in enumerate(timesteps):
        t_prev = timesteps[i + 1] if i + 1 < len(timesteps) else -1
        a = schedule.alphas_cumprod[t].item()
        a_prev = schedule.alphas_cumprod[t_prev].item() if t_prev >= 0 else 1.0
        sig2 = eta ** 2 * (1 - a_prev) / (1 - a) * (1 - a / a_prev)
        gain = ((a_prev * a) ** 0.5 * S ** 2 + ((1 - a_prev - sig2) * (1 - a)) ** 0.5) / (a * S ** 2 + 1 - a)
        var = gain ** 2 * var + sig2
    return var ** 0.5


@pytest.mark.parametrize("t", [0, 10, 250, 999])
def test_q_sample_marginal_statistics(t):
    sched = NoiseSchedule()
    n = 200_000
    x0 = MU.expand(n, DIM).double()
    noise = torch.randn(n, DIM, generator=torch.Generator().manual_seed(t), dtype=torch.float64)
    x_t = sched.q_sample(x0, torch.full((n,), t), noise)
    a = sched.alphas_cumprod[t]
    assert torch.allclose(x_t.mean(0), a.sqrt() * MU.double(), atol=5 * (1 / n) ** 0.5)
    assert torch.allclose(x_t.var(0), (1 - a).expand(DIM), rtol=0.02, atol=1e-6)


def test_predict_x0_inverts_q_sample():
    sched = NoiseSchedule(schedule="cosine")
    g = torch.Generator().manual_seed(1)
    x0, noise = torch.randn(8, 3, 5, generator=g), torch.randn(8, 3, 5, generator=g)
    t = torch.randint(0, sched.steps, (8,), generator=g)
    x_t = sched.q_sample(x0, t, noise)
    assert torch.allclose(sched.predict_x0(x_t, t, noise), x0, atol=1e-3)


@pytest.mark.parametrize("t", [1, 5, 100, 500, 999])
def test_ddim_eta1_step_matches_ddpm_posterior(t):
    sched = NoiseSchedule()
    eps_fn = linear_eps_fn()
    x_t = torch.randn(16, DIM, generator=torch.Generator().manual_seed(t), dtype=torch.float64)
    tt = torch.full((16,), t)
    x0_hat = sched.predict_x0(x_t, tt, eps_fn(x_t, tt))
    post_mean, post_var = sched.posterior_mean_variance(x0_hat, x_t, tt)
    ones = torch.ones_like(x_t)
    ddim_mean = ddim_step(eps_fn, sched, x_t, t, t - 1, eta=1.0, noise=None)
    ddim_std = ddim_step(eps_fn, sched, x_t, t, t - 1, eta=1.0, noise=ones) - ddim_mean
    assert torch.allclose(ddim_mean, post_mean, rtol=1e-6, atol=1e-8)
    assert torch.allclose(ddim_std, post_var.sqrt().expand_as(x_t), rtol=1e-6, atol=1e-10)
    assert torch.allclose(ddpm_step(eps_fn, sched, x_t, t, None), post_mean)
    assert torch.allclose(ddpm_step(eps_fn, sched, x_t, t, ones) - post_mean, post_var.sqrt().expand_as(x_t))


def test_ddim_eta1_all_steps_reproduces_ddpm_sampler():
    sched = NoiseSchedule(steps=50)
    eps_fn = linear_eps_fn(3)
    a = ddpm_sample(eps_fn, sched, (6, DIM), generator=torch.Generator().manual_seed(7))
    b = ddim_sample(eps_fn, sched, (6, DIM), steps=50, eta=1.0, generator=torch.Generator().manual_seed(7))
    assert torch.allclose(a, b, atol=1e-4)


def test_ddim_eta0_is_deterministic_given_x_T():
    sched = NoiseSchedule()
    eps_fn = gaussian_oracle(sched)
    x_T = torch.randn(32, DIM, generator=torch.Generator().manual_seed(0))
    a = ddim_sample(eps_fn, sched, x_T.shape, steps=10, x_T=x_T, generator=torch.Generator().manual_seed(1))
    b = ddim_sample(eps_fn, sched, x_T.shape, steps=10, x_T=x_T, generator=torch.Generator().manual_seed(2))
    assert torch.equal(a, b)
    assert torch.equal(x_T, torch.randn(32, DIM, generator=torch.Generator().manual_seed(0)))  # x_T not mutated


def test_ddim_timesteps_cover_range():
    assert ddim_timesteps(1000, 10)[0] == 999 and ddim_timesteps(1000, 10)[-1] == 0
    assert len(ddim_timesteps(1000, 10)) == 10
    assert ddim_timesteps(5, 50) == [4, 3, 2, 1, 0]
    assert ddim_timesteps(1000, 1) == [999]


@pytest.mark.parametrize("steps,eta", [(1000, 1.0), (10, 0.0), (20, 0.0), (20, 1.0)])
def test_samplers_recover_gaussian_data(steps, eta):
    """(1000, 1.0) runs ddpm_sample; the rest run ddim_sample with that many steps."""
    sched = NoiseSchedule()
    eps_fn = gaussian_oracle(sched)
    g, n = torch.Generator().manual_seed(42), 4000
    if steps == sched.steps:
        x = ddpm_sample(eps_fn, sched, (n, DIM), generator=g)
    else:
        x = ddim_sample(eps_fn, sched, (n, DIM), steps=steps, eta=eta, generator=g)
    assert torch.isfinite(x).all()
    assert torch.allclose(x.mean(0), MU, atol=0.05)
    std = x.std(0)
    expected = expected_sample_std(sched, ddim_timesteps(sched.steps, steps), eta)
    assert torch.allclose(std, torch.full((DIM,), expected), rtol=0.06)
    assert ((std > 0.5 * S) & (std < 1.1 * S)).all()


def test_clip_x0_bounds_final_sample():
    sched = NoiseSchedule(steps=100)
    eps_fn = gaussian_oracle(sched)
    x = ddim_sample(eps_fn, sched, (64, DIM), steps=10, clip_x0=1.0, generator=torch.Generator().manual_seed(0))
    assert x.abs().max() <= 1.0 + 1e-6


def test_diffusion_loss_oracle_beats_zero_predictor_and_is_reproducible():
    sched = NoiseSchedule()
    x0 = MU + S * torch.randn(2048, DIM, generator=torch.Generator().manual_seed(0))
    oracle = diffusion_loss(gaussian_oracle(sched), sched, x0, generator=torch.Generator().manual_seed(1))
    zero = diffusion_loss(lambda x, t: torch.zeros_like(x), sched, x0, generator=torch.Generator().manual_seed(1))
    again = diffusion_loss(gaussian_oracle(sched), sched, x0, generator=torch.Generator().manual_seed(1))
    assert oracle.dim() == 0 and torch.equal(oracle, again)
    assert abs(zero.item() - 1.0) < 0.05 and oracle.item() < 0.5 * zero.item()


def test_diffusion_loss_backpropagates():
    sched = NoiseSchedule(steps=100)
    net = torch.nn.Linear(DIM, DIM)
    loss = diffusion_loss(lambda x, t: net(x), sched, torch.randn(16, DIM), generator=torch.Generator().manual_seed(0))
    loss.backward()
    assert net.weight.grad is not None and torch.isfinite(net.weight.grad).all()


@pytest.mark.parametrize("kwargs", [
    dict(steps=0), dict(steps=2.5), dict(beta_start=0.0), dict(beta_start=0.03, beta_end=0.02),
    dict(beta_end=1.0), dict(beta_start=-1e-4), dict(schedule="quadratic"),
])
def test_bad_schedule_args_raise(kwargs):
    with pytest.raises(ValueError):
        NoiseSchedule(**kwargs)


def test_bad_eta_raises():
    sched = NoiseSchedule(steps=10)
    with pytest.raises(ValueError):
        ddim_sample(linear_eps_fn(), sched, (2, DIM), eta=1.5)


@pytest.mark.parametrize("steps", [1, 10, 1000])
def test_cosine_alphas_cumprod_monotone_in_unit_interval(steps):
    abar = NoiseSchedule(steps=steps, schedule="cosine").alphas_cumprod
    assert abar.dtype == torch.float64
    assert (abar > 0).all() and (abar <= 1).all()
    assert (abar[1:] < abar[:-1]).all()
