"""Model-agnostic Gaussian diffusion: noise schedules, the training loss, DDPM and DDIM samplers.

The samplers take any callable ``eps_fn(x_t, t) -> eps`` where ``x_t`` is (B, ...) and ``t`` is a (B,)
long tensor of timesteps in [0, steps). Timestep ``-1`` stands for "clean data" (abar = 1), so the
last sampler step from ``t`` to ``-1`` returns the predicted x0. A network may predict epsilon, x0 or
v (Salimans & Ho 2022); ``as_eps_fn`` turns its output into epsilon, and ``diffusion_loss`` trains it
with a uniform or a min-SNR (Hang et al. 2023) weighting over timesteps.
"""
from __future__ import annotations

import math
from typing import Callable

import torch
import torch.nn.functional as F

EpsFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
SCHEDULES = ("linear", "scaled_linear", "cosine")
PREDICTIONS = ("eps", "x0", "v")
WEIGHTINGS = ("uniform", "min_snr")


class NoiseSchedule:
    """Forward-process schedule: betas, alphas and their cumulative products (float64)."""

    def __init__(self, steps: int = 1000, schedule: str = "linear", beta_start: float = 1e-4,
                 beta_end: float = 0.02):
        if int(steps) != steps or steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {steps}")
        if not 0.0 < beta_start < beta_end < 1.0:
            raise ValueError(f"need 0 < beta_start < beta_end < 1, got {beta_start}, {beta_end}")
        self.steps, self.schedule = int(steps), schedule
        if schedule == "linear":
            betas = torch.linspace(beta_start, beta_end, self.steps, dtype=torch.float64)
        elif schedule == "scaled_linear":  # linear in sqrt(beta) (Stable Diffusion's, the official code's)
            betas = torch.linspace(beta_start ** 0.5, beta_end ** 0.5, self.steps, dtype=torch.float64) ** 2
        elif schedule == "cosine":
            betas = _cosine_betas(self.steps)
        else:
            raise ValueError(f"unknown schedule {schedule!r}, expected one of {SCHEDULES}")
        self.betas = betas
        self.alphas = 1.0 - betas
        self.alphas_cumprod = torch.cumprod(self.alphas, dim=0)
        self.alphas_cumprod_prev = torch.cat([torch.ones(1, dtype=torch.float64), self.alphas_cumprod[:-1]])
        # beta-tilde; exactly 0 at t = 0 because abar_{-1} = 1.
        self.posterior_variance = betas * (1.0 - self.alphas_cumprod_prev) / (1.0 - self.alphas_cumprod)
        # Precomputed so each sampler step is a few gathers, not fresh float64 arithmetic over all steps.
        self._abar_padded = torch.cat([torch.ones(1, dtype=torch.float64), self.alphas_cumprod])
        self._coef_x0 = betas * self.alphas_cumprod_prev.sqrt() / (1.0 - self.alphas_cumprod)
        self._coef_xt = (1.0 - self.alphas_cumprod_prev) * self.alphas.sqrt() / (1.0 - self.alphas_cumprod)

    def abar(self, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """alphas_cumprod at timesteps t (-1 gives 1), shaped to broadcast against ``like``."""
        return _gather(self._abar_padded, _as_t(t, like) + 1, like)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Sample x_t ~ q(x_t | x0) = N(sqrt(abar_t) x0, (1 - abar_t) I) with the given noise."""
        a = self.abar(t, x0)
        return a.sqrt() * x0 + (1.0 - a).sqrt() * noise

    def posterior_mean_variance(self, x0: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor):
        """Mean and variance of the DDPM posterior q(x_{t-1} | x_t, x0)."""
        t = _as_t(t, x_t)
        mean = _gather(self._coef_x0, t, x_t) * x0 + _gather(self._coef_xt, t, x_t) * x_t
        return mean, _gather(self.posterior_variance, t, x_t)

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
        """Invert q_sample: x0 = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)."""
        a = self.abar(_as_t(t, x_t), x_t)
        return (x_t - (1.0 - a).sqrt() * eps) / a.sqrt()

    def predict_eps(self, x_t: torch.Tensor, t: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        """Noise consistent with x_t and x0: eps = (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t)."""
        a = self.abar(_as_t(t, x_t), x_t)
        return (x_t - a.sqrt() * x0) / (1.0 - a).sqrt()


def _cosine_betas(steps: int, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """Nichol & Dhariwal (2021) cosine schedule."""
    u = torch.arange(steps + 1, dtype=torch.float64) / steps
    f = torch.cos((u + s) / (1.0 + s) * math.pi / 2) ** 2
    # Clipping keeps the final beta < 1 so abar stays strictly positive and x0 stays recoverable.
    return (1.0 - f[1:] / f[:-1]).clamp(max=max_beta)


def _as_t(t, x: torch.Tensor) -> torch.Tensor:
    """Broadcast an int or (B,) tensor of timesteps to a (B,) long tensor on x's device."""
    t = torch.as_tensor(t, dtype=torch.long, device=x.device)
    return t.expand(x.shape[0]) if t.dim() == 0 else t


def _gather(values: torch.Tensor, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """values[t] cast to like's dtype/device, viewed as (B, 1, ..., 1)."""
    t = _as_t(t, like)
    out = values.to(like.device)[t].to(like.dtype)
    return out.view(-1, *([1] * (like.dim() - 1)))


def _check(name: str, value: str, allowed: tuple) -> str:
    if value not in allowed:
        raise ValueError(f"{name} = {value!r}: must be one of {allowed}")
    return value


def as_eps_fn(model_fn: EpsFn, schedule: NoiseSchedule, prediction: str = "eps") -> EpsFn:
    """The sampler's eps_fn of a network that predicts epsilon, x0 or v."""
    _check("prediction", prediction, PREDICTIONS)
    if prediction == "eps":
        return model_fn

    def eps_fn(x_t, t):
        out = model_fn(x_t, t)
        if prediction == "x0":
            return schedule.predict_eps(x_t, t, out)
        a = schedule.abar(_as_t(t, x_t), x_t)
        return (1.0 - a).sqrt() * x_t + a.sqrt() * out  # v = sqrt(abar) eps - sqrt(1 - abar) x0

    return eps_fn


def diffusion_loss(model_fn: EpsFn, schedule: NoiseSchedule, x0: torch.Tensor,
                   generator: torch.Generator | None = None, prediction: str = "eps",
                   weighting: str = "uniform", snr_gamma: float = 5.0,
                   x0_penalty: Callable[[torch.Tensor], torch.Tensor] | None = None,
                   weight: torch.Tensor | None = None) -> torch.Tensor:
    """MSE of the network's target (epsilon, x0 or v) at a uniformly drawn timestep per sample.

    weighting "min_snr" weights each sample by min(SNR, gamma) in x0 units, i.e. min(SNR, gamma) / SNR
    for epsilon and min(SNR, gamma) / (SNR + 1) for v; "uniform" leaves the chosen target unweighted.
    x0_penalty: a per-sample penalty (B,) of the network's x0 estimate, added weighted by abar_t: the
    nearly clean steps, whose estimate must be a real sample, carry it; the noisiest, whose best estimate
    is a blurred mean, do not.
    weight: 0/1 (or any non-negative) weights broadcasting against x0; the loss is the weighted mean, so
    entries of weight 0 (values the sampler is told, not asked for) neither count nor dilute the rest.
    """
    _check("prediction", prediction, PREDICTIONS)
    _check("weighting", weighting, WEIGHTINGS)
    t = torch.randint(0, schedule.steps, (x0.shape[0],), generator=generator, device=x0.device)
    noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
    x_t = schedule.q_sample(x0, t, noise)
    out = model_fn(x_t, t)
    a = schedule.abar(t, x0)
    target = {"eps": noise, "x0": x0, "v": a.sqrt() * noise - (1.0 - a).sqrt() * x0}[prediction]
    if weighting == "uniform":
        loss = weighted_mean((out - target) ** 2, weight)
    else:
        snr = a / (1.0 - a)
        w = snr.clamp(max=snr_gamma) / {"eps": snr, "x0": torch.ones_like(snr), "v": snr + 1.0}[prediction]
        loss = weighted_mean(w * (out - target) ** 2, weight)
    if x0_penalty is None:
        return loss
    x0_hat = {"eps": lambda: schedule.predict_x0(x_t, t, out), "x0": lambda: out,
              "v": lambda: a.sqrt() * x_t - (1.0 - a).sqrt() * out}[prediction]()
    return loss + (a.flatten() * x0_penalty(x0_hat)).mean()


def weighted_mean(values: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """The mean of values, or their weighted mean for weights broadcasting against them."""
    if weight is None:
        return values.mean()
    w = weight.to(values.dtype).expand_as(values)
    return (values * w).sum() / w.sum().clamp_min(1e-12)


def _x0_and_eps(eps_fn: EpsFn, schedule: NoiseSchedule, x_t: torch.Tensor, t: torch.Tensor,
                clip_x0: float | None):
    """Predicted x0 and eps; after clipping x0, eps is recomputed so the two stay consistent with x_t.

    clip_x0: a bound b (x0 in [-b, b]) or a (lo, hi) pair of tensors broadcasting against x0 (per axis).
    """
    eps = eps_fn(x_t, t)
    x0 = schedule.predict_x0(x_t, t, eps)
    if clip_x0 is not None:
        lo, hi = clip_x0 if isinstance(clip_x0, tuple) else (-clip_x0, clip_x0)
        x0 = x0.clamp(lo, hi)
        eps = schedule.predict_eps(x_t, t, x0)
    return x0, eps


def ddpm_step(eps_fn: EpsFn, schedule: NoiseSchedule, x_t: torch.Tensor, t, noise: torch.Tensor | None = None,
              clip_x0: float | None = None) -> torch.Tensor:
    """One ancestral step x_t -> x_{t-1}: posterior mean at predicted x0 + sqrt(beta-tilde) * noise (None: mean)."""
    t = _as_t(t, x_t)
    x0, _ = _x0_and_eps(eps_fn, schedule, x_t, t, clip_x0)
    mean, var = schedule.posterior_mean_variance(x0, x_t, t)
    return mean if noise is None else mean + var.sqrt() * noise


def ddim_step(eps_fn: EpsFn, schedule: NoiseSchedule, x_t: torch.Tensor, t, t_prev, eta: float = 0.0,
              noise: torch.Tensor | None = None, clip_x0: float | None = None) -> torch.Tensor:
    """One DDIM step x_t -> x_{t_prev} (t_prev = -1: to data); noise None gives the step's mean."""
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"eta must be in [0, 1], got {eta}")
    t, t_prev = _as_t(t, x_t), _as_t(t_prev, x_t)
    x0, eps = _x0_and_eps(eps_fn, schedule, x_t, t, clip_x0)
    a_t, a_prev = schedule.abar(t, x_t), schedule.abar(t_prev, x_t)
    # Song et al. (2021) eq. 16; with eta = 1 and t_prev = t - 1, sigma^2 is exactly beta-tilde.
    sigma = eta * ((1.0 - a_prev) / (1.0 - a_t) * (1.0 - a_t / a_prev)).clamp(min=0.0).sqrt()
    direction = (1.0 - a_prev - sigma ** 2).clamp(min=0.0).sqrt() * eps
    mean = a_prev.sqrt() * x0 + direction
    return mean if noise is None else mean + sigma * noise


def ddim_timesteps(total: int, steps: int) -> list[int]:
    """Evenly spaced descending timesteps from total-1 down to 0 (just [total-1] when steps == 1)."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    steps = min(steps, total)
    if steps == 1:
        return [total - 1]
    # Spacing (total-1)/(steps-1) >= 1 so rounding cannot produce duplicates.
    ts = torch.linspace(0, total - 1, steps, dtype=torch.float64).round().long().tolist()
    return ts[::-1]


def _init_x(shape, generator, device, x_T):
    """Starting noise x_T (given or drawn) and the device the sampler runs on."""
    if x_T is not None:
        return x_T.clone(), x_T.device
    device = torch.device(device) if device is not None else torch.device("cpu")
    return torch.randn(tuple(shape), generator=generator, device=device), device


@torch.no_grad()
def ddpm_sample(eps_fn: EpsFn, schedule: NoiseSchedule, shape, generator: torch.Generator | None = None,
                device=None, clip_x0: float | None = None, x_T: torch.Tensor | None = None) -> torch.Tensor:
    """Ancestral DDPM sampling over all steps with variance beta-tilde."""
    x, device = _init_x(shape, generator, device, x_T)
    for t in range(schedule.steps - 1, -1, -1):
        # No noise at t = 0 (beta-tilde is 0 there); skipping the draw keeps RNG use aligned with DDIM.
        noise = torch.randn(x.shape, generator=generator, device=device, dtype=x.dtype) if t > 0 else None
        x = ddpm_step(eps_fn, schedule, x, t, noise, clip_x0)
    return x


@torch.no_grad()
def ddim_sample(eps_fn: EpsFn, schedule: NoiseSchedule, shape, steps: int = 10, eta: float = 0.0,
                generator: torch.Generator | None = None, device=None, clip_x0: float | None = None,
                x_T: torch.Tensor | None = None, last: int | None = None) -> torch.Tensor:
    """DDIM sampling over ``steps`` evenly spaced timesteps; eta = 0 deterministic, eta = 1 over all steps is DDPM.

    last: run only the last ``last`` of those steps, from x_T taken as a sample at the first of them
    (ddim_timesteps(...)[-last]; warm_start makes one from a guess); None runs them all.
    """
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"eta must be in [0, 1], got {eta}")
    x, device = _init_x(shape, generator, device, x_T)
    ts = ddim_timesteps(schedule.steps, steps)
    if last is not None:
        if not 1 <= last <= len(ts) or x_T is None:
            raise ValueError(f"last = {last}: must be in [1, {len(ts)}] with a given x_T")
        ts = ts[-last:]
    for i, t in enumerate(ts):
        t_prev = ts[i + 1] if i + 1 < len(ts) else -1
        stochastic = eta > 0 and t_prev >= 0
        noise = torch.randn(x.shape, generator=generator, device=device, dtype=x.dtype) if stochastic else None
        x = ddim_step(eps_fn, schedule, x, t, t_prev, eta, noise, clip_x0)
    return x


def warm_start(schedule: NoiseSchedule, guess: torch.Tensor, steps: int, last: int,
               generator: torch.Generator | None = None) -> torch.Tensor:
    """x_t for ddim_sample(..., x_T=..., last=last): the guess (an estimate of x0, such as the previous
    frame's) noised to the first timestep of the last `last` DDIM steps (SDEdit, Meng et al. 2022): the
    sampler keeps the guess's coarse shape and redraws its detail from the condition."""
    ts = ddim_timesteps(schedule.steps, steps)
    if not 1 <= last <= len(ts):
        raise ValueError(f"last = {last}: must be in [1, {len(ts)}]")
    t = ts[-last]
    noise = torch.randn(guess.shape, generator=generator, device=guess.device, dtype=guess.dtype)
    return schedule.q_sample(guess, torch.full((guess.shape[0],), t, device=guess.device), noise)
