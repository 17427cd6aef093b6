"""DPM and DDM: a network plus how it is trained and sampled (diffusion or the regression ablation).

The networks (networks.py) know nothing of noise schedules; a predictor holds the network, its objective
(Diffusion: schedule and sampler; Regression: the ablation's loss; one per variant, OBJECTIVES) and the
normalisation statistics, gives the training loss, and turns world-frame inputs into world-frame
predictions (several samples each for a stochastic objective).
"""
from __future__ import annotations

import ctypes
import sys

import numpy as np
import torch

from ..data.datasets import DynamicsPrior, DynamicsStats, PerceptionStats, grasp_masks, history_centre
from .config import DiffusionParams
from .diffusion import (PREDICTIONS, NoiseSchedule, as_eps_fn, ddim_sample, ddpm_sample, diffusion_loss,
                        warm_start, weighted_mean)

# Elementwise losses of the regression variant (params: dpm/ddm.regression.loss), averaged by weighted_mean.
REGRESSION_LOSSES = {"mse": lambda out, target: (out - target) ** 2, "l1": lambda out, target: (out - target).abs()}


_FREED_MEMORY_KEPT = False


def keep_freed_memory() -> None:
    """Let glibc keep freed memory for the next allocation (once per process; no-op elsewhere).

    By default glibc serves a large block (a sampler step's (B*F, V, hidden) activations are ~10 MB)
    with a fresh mmap and returns it to the OS on free, so every step pays the page faults of touching
    new memory again (measured: a quarter of a DDIM-10 call's CPU time in the kernel). A fixed mmap
    threshold of 256 MB and a trim threshold of 1 GB make such blocks heap memory that is reused. Only
    the allocator's policy changes: no value does; the process keeps its peak heap.
    """
    global _FREED_MEMORY_KEPT
    if _FREED_MEMORY_KEPT or not sys.platform.startswith("linux"):
        return
    _FREED_MEMORY_KEPT = True
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 256 << 20)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):  # not glibc
        pass


# Targets are normalised to unit spread; at the noisiest steps x0 = (x_t - sqrt(1-abar) eps) / sqrt(abar)
# divides by ~0, so the predicted x0 is clamped to a range no real target leaves.
CLIP_X0 = 3.0


def _sample(eps_fn, schedule, shape, sample_steps, eta, generator, device, clip_x0=CLIP_X0):
    if sample_steps >= schedule.steps and eta == 1.0:
        return ddpm_sample(eps_fn, schedule, shape, generator=generator, device=device, clip_x0=clip_x0)
    return ddim_sample(eps_fn, schedule, shape, steps=sample_steps, eta=eta, generator=generator, device=device,
                       clip_x0=clip_x0)


class Diffusion:
    """The diffusion variant's objective: schedule, what the network predicts, loss weighting, sampler.

    Built by keyword from a validated `dpm.diffusion` / `ddm.diffusion` section or a saved model's copy of
    it (``Diffusion(**section.model_dump())``); it has no defaults of its own.
    """

    name = "diffusion"
    stochastic = True  # every sample is a fresh draw

    def __init__(self, *, steps: int, schedule: str, prediction: str, weighting: str, sample_steps: int, eta: float):
        self.schedule = NoiseSchedule(steps, schedule)
        self.sample_steps, self.eta, self.prediction, self.weighting = sample_steps, eta, prediction, weighting
        if prediction not in PREDICTIONS:
            raise ValueError(f"prediction = {prediction!r}: must be one of {PREDICTIONS}")

    def loss(self, model_fn, x0, generator, penalty=None, weight=None):
        """The diffusion loss; penalty(x0 estimate) -> (B,), if given, is added on the estimate (weighted
        by abar_t, diffusion_loss); weight (broadcasting against x0) makes it a weighted mean."""
        return diffusion_loss(model_fn, self.schedule, x0, generator, self.prediction, self.weighting,
                              x0_penalty=penalty, weight=weight)

    def sample(self, model_fn, shape, sample_steps, eta, generator, device, clip_x0, guess=None, last=None):
        """Samples of the given shape; with a guess (an x0 of that shape) and last, the last `last` DDIM
        steps from the guess noised to the first of them (diffusion.warm_start)."""
        eps_fn = as_eps_fn(model_fn, self.schedule, self.prediction)
        steps, eta = sample_steps or self.sample_steps, self.eta if eta is None else eta
        if guess is None:
            return _sample(eps_fn, self.schedule, shape, steps, eta, generator, device, clip_x0)
        x_t = warm_start(self.schedule, guess, steps, last, generator)
        return ddim_sample(eps_fn, self.schedule, shape, steps=steps, eta=eta, generator=generator, device=device,
                           clip_x0=clip_x0, x_T=x_t, last=last)

    def predict(self, denoiser, shape, samples, sample_steps, eta, generator, device, clip_x0, guess=None,
                last=None):
        """(samples, *shape) draws; denoiser(copies) is the network as a function of (x, t) for that many
        copies of the batch; guess (*shape), if given, warm-starts every sample's last `last` steps."""
        b = shape[0]
        if guess is not None:
            guess = guess.repeat(samples, *([1] * (guess.dim() - 1)))
        return self.sample(denoiser(samples), (samples * b, *shape[1:]), sample_steps, eta, generator, device,
                           clip_x0, guess, last).unflatten(0, (samples, b))


class Regression:
    """The regression ablation's objective: the same network fed x = 0 and t = 0 predicts the target itself."""

    name = "regression"
    stochastic = False  # one prediction, whatever the number of samples asked for

    def __init__(self, loss: str):
        if loss not in REGRESSION_LOSSES:
            raise ValueError(f"regression loss = {loss!r}: must be one of {sorted(REGRESSION_LOSSES)}")
        self.fn = REGRESSION_LOSSES[loss]

    def loss(self, model_fn, target, generator, penalty=None, weight=None):
        """The loss of the prediction (a weighted mean with weight, broadcasting against the target);
        penalty(prediction) -> (B,), if given, is added (its mean)."""
        out = model_fn(torch.zeros_like(target), target.new_zeros(len(target)))
        return weighted_mean(self.fn(out, target), weight) + (0.0 if penalty is None else penalty(out).mean())

    def predict(self, denoiser, shape, samples, sample_steps, eta, generator, device, clip_x0, guess=None,
                last=None):
        """(1, *shape): the one prediction (a guess has no sampler to start: it is not used)."""
        return denoiser(1)(torch.zeros(shape, device=device), torch.zeros(shape[0], device=device))[None]


OBJECTIVES = {"diffusion": lambda saved: Diffusion(**DiffusionParams(**saved["diffusion"]).model_dump()),
              "regression": lambda saved: Regression(saved["regression"]["loss"])}


def objective_of(saved: dict) -> Diffusion | Regression:
    """The objective of a saved model's variant (train/saved.model_config): its diffusion recipe, or the
    regression loss."""
    if saved["variant"] not in OBJECTIVES:
        raise ValueError(f"variant = {saved['variant']!r}: must be one of {tuple(OBJECTIVES)}")
    return OBJECTIVES[saved["variant"]](saved)


class PerceptionPredictor:
    """The DPM (or its regression ablation): fused point cloud -> template-ordered mesh.

    shape: a penalty of a predicted mesh (models/shape.EdgeLengthLoss) added to the training loss, on the
    diffusion variant's x0 estimate and on the regression's prediction alike; None: the vertex loss alone.
    """

    def __init__(self, net, objective: Diffusion | Regression, stats: PerceptionStats, shape=None):
        self.net, self.objective, self.stats, self.shape = net, objective, stats, shape
        self.variant, self.stochastic = objective.name, objective.stochastic

    def loss(self, net, batch, generator=None) -> torch.Tensor:
        """Training loss of one batch (the diffusion loss, or the regression loss on the target), with the
        shape penalty if any."""
        points = batch["points"]
        return self.objective.loss(lambda x, t: net(x, t, points), batch["target"], generator, self.shape)

    @torch.no_grad()
    def predict(self, points_world: torch.Tensor, samples: int = 1, generator=None, sample_steps=None,
                eta=None, guess: torch.Tensor | None = None, track_steps: int = 0) -> torch.Tensor:
        """Mesh vertices (S, B, V, 3) in metres for fused clouds (B, N, 3) in metres (S = 1 for regression).

        guess (B, V, 3) in metres (an estimate of the same garment a moment before) and track_steps > 0: the
        diffusion variant runs only its last track_steps sampler steps, from the guess noised to the first
        of them, so that the estimate keeps the guess's coarse shape (diffusion.warm_start); without them,
        or for the regression variant, the estimate is made from the cloud alone.
        """
        self.net.eval()
        centre = points_world.mean(dim=1, keepdim=True)
        pts = (points_world - centre) / self.stats.pos_scale
        b, v = pts.shape[0], self.net.tokenizer.patch_of_vertex.shape[0]
        denoiser = lambda copies: (lambda x, t, rep=pts.repeat(copies, 1, 1): self.net(x, t, rep))  # noqa: E731
        start = dict(guess=(guess.to(pts) - centre) / self.stats.pos_scale, last=track_steps) \
            if guess is not None and track_steps else {}
        out = self.objective.predict(denoiser, (b, v, 3), samples, sample_steps, eta, generator, pts.device, CLIP_X0,
                                     **start)
        return out * self.stats.pos_scale + centre[None]


def _tracked(predictor, guess, track_steps: int) -> dict:
    """predict's keywords for a warm start from guess (world, (B, V, 3) array or None): none where there is
    no guess, no tracking, or no sampler to start (regression, template fit)."""
    if guess is None or not track_steps or not getattr(predictor, "stochastic", False):
        return {}
    return {"guess": torch.as_tensor(np.asarray(guess, np.float32)), "track_steps": track_steps}


@torch.no_grad()
def estimate(perception, observation_points: np.ndarray, seed: int, guess: np.ndarray | None = None,
             track_steps: int = 0) -> np.ndarray:
    """One mesh estimate (V, 3) of a fused cloud (first sample for a diffusion model), as the closed-loop
    trials and the service make it; with guess (V, 3), the previous estimate of the same garment, and
    track_steps > 0, tracked from it (PerceptionPredictor.predict)."""
    g = torch.Generator().manual_seed(seed)
    points = torch.from_numpy(observation_points[None].astype(np.float32))
    start = _tracked(perception, None if guess is None else guess[None], track_steps)
    return perception.predict(points, generator=g, **start)[0, 0].numpy()


@torch.no_grad()
def estimates(predictor, clouds: np.ndarray, samples: int = 1, seed: int = 0, batch: int = 16) -> np.ndarray:
    """Mesh estimates (S, N, V, 3) of fused clouds (N, P, 3), in metres (S = 1 for a regression), from one
    generator of the seed in cloud order (the evaluate stage's and the dynamics validation's estimates)."""
    g = torch.Generator().manual_seed(seed)
    s = samples if predictor.stochastic else 1
    out = [predictor.predict(torch.from_numpy(np.ascontiguousarray(clouds[a:a + batch])), samples=s,
                             generator=g).numpy() for a in range(0, len(clouds), batch)]
    return np.concatenate(out, axis=1)


@torch.no_grad()
def sequence_estimates(predictor, clouds: np.ndarray, seed: int = 0, track_steps: int = 0,
                       batch: int = 16) -> np.ndarray:
    """Mesh estimates (E, F, V, 3) of E sequences of F fused clouds (E, F, P, 3), in metres: the frames of an
    episode as a robot sees them, one sample each.

    track_steps 0 (or a model with no sampler): every cloud estimated alone, exactly estimates() of the
    clouds in sequence, then frame, order. track_steps > 0: each sequence's first frame alone, every later
    frame tracked from the sequence's estimate of the frame before (PerceptionPredictor.predict), so that
    consecutive estimates share their error and the velocity between them is the garment's; one generator
    of the seed over frames in order, sequences in order within a frame.
    """
    e, f = clouds.shape[:2]
    if not track_steps or not predictor.stochastic:
        flat = estimates(predictor, clouds.reshape(e * f, *clouds.shape[2:]), 1, seed, batch)[0]
        return flat.reshape(e, f, *flat.shape[1:])
    g = torch.Generator().manual_seed(seed)
    frames, prev = [], None
    for k in range(f):
        parts = [predictor.predict(torch.from_numpy(np.ascontiguousarray(clouds[a:a + batch, k])), generator=g,
                                   **_tracked(predictor, None if prev is None else prev[a:a + batch], track_steps)
                                   )[0].numpy() for a in range(0, e, batch)]
        prev = np.concatenate(parts)
        frames.append(prev)
    return np.stack(frames, axis=1)


class DynamicsPredictor:
    """The DDM (or its regression ablation): history + grasp + actions -> future meshes.

    prior (data.datasets.DynamicsPrior) says how positions are centred and whether grasped vertices
    are pinned to the action; the velocity and vertex-action inputs are the network's (DynamicsNet).
    history_noise_m: Gaussian noise (m) added to the history positions in training, against the drift
    of the model's own rollouts.
    cache_history: predict encodes each distinct history once per call and denoises the future frames
    alone against it (DynamicsNet.prepare / forward_cached, with the inference kernels of the blocks),
    and lets the process keep freed memory (keep_freed_memory); False runs every frame at every step
    through the training path, as before the cache (same samples for the same noise;
    benchmarks/plan_speed.py times both).
    """

    cache_history: bool = True

    def __init__(self, net, objective: Diffusion | Regression, stats: DynamicsStats, *, hand_radius_m: float,
                 prior: DynamicsPrior, history_noise_m: float):
        self.net, self.objective, self.stats = net, objective, stats
        self.variant, self.stochastic = objective.name, objective.stochastic
        self.hand_radius_m, self.prior, self.history_noise_m = hand_radius_m, prior, history_noise_m

    @property
    def history(self) -> int:
        return self.net.n_history

    @property
    def future(self) -> int:
        return self.net.n_future

    def _clip(self, pinned=None, known=None, copies: int = 1):
        """x0 bounds of the sampler: the training targets' per-axis range with 10% margin (else +-CLIP_X0);
        for a residual model, the widest change between two targets. With pinned (B, F, V, 1) vertices and
        their known targets (B, F, V, 3) (_pinned), both bounds are the known value there: the sampler is
        told what it is not asked for (repeated for `copies` samples)."""
        s = self.stats
        if s.target_lo is None:
            lo, hi = torch.tensor(-CLIP_X0), torch.tensor(CLIP_X0)
        else:
            lo, hi = np.asarray(s.target_lo, np.float32), np.asarray(s.target_hi, np.float32)
            if self.prior.residual_velocity:
                lo, hi = lo - hi, hi - lo
            pad = 0.1 * (hi - lo)
            lo, hi = torch.from_numpy(lo - pad), torch.from_numpy(hi + pad)
        if pinned is None:
            return (lo, hi) if s.target_lo is not None else CLIP_X0
        rep = (copies,) + (1,) * (known.dim() - 1)
        pinned, known = pinned.repeat(rep), known.repeat(rep)
        return torch.where(pinned, known, lo.to(known)), torch.where(pinned, known, hi.to(known))

    def _pinned(self, hist, mask, acts):
        """Where the prior pins vertices to the action (pin_grasp): (pinned (B, F, V, 1) bool, their
        targets (B, F, V, 3) in target units, the action's step less the reference), else (None, None).
        Normalised history, grasp masks (B, F, V) (or one per window, (B, V)) and normalised actions
        (B, F, 3), as the network gets them.

        A pinned vertex's prediction is overwritten by the action, so its target is known: it is out of
        the loss, out of the clip statistics (DynamicsWindows) and given to the sampler as known."""
        if not self.prior.pin_grasp:
            return None, None
        s = self.stats
        if mask.dim() == 2:
            mask = mask[:, None].expand(-1, acts.shape[1], -1)
        step = acts * torch.as_tensor(s.action_std, dtype=acts.dtype, device=acts.device)
        known = (step[:, :, None] - torch.as_tensor(s.disp_mean, dtype=acts.dtype, device=acts.device)) \
            / torch.as_tensor(s.disp_std, dtype=acts.dtype, device=acts.device)
        known = (known - self._reference(hist)).expand(-1, -1, mask.shape[2], -1)
        return (mask > 0)[..., None], known

    def _reference(self, hist: torch.Tensor) -> torch.Tensor | float:
        """What the network's output is added to, in target units (B, 1, V, 3): the last observed
        displacement for a residual model (prior.residual_velocity), else 0."""
        if not self.prior.residual_velocity:
            return 0.0
        s = self.stats
        last = (hist[:, -1:] - hist[:, -2:-1]) * s.pos_scale
        return (last - torch.as_tensor(s.disp_mean, dtype=hist.dtype)) / torch.as_tensor(s.disp_std, dtype=hist.dtype)

    def loss(self, net, batch, generator=None) -> torch.Tensor:
        """Training loss of one batch of windows."""
        target, hist = batch["target"], batch["history"]
        if self.history_noise_m > 0:
            noise = torch.randn(hist.shape, generator=generator, device=hist.device, dtype=hist.dtype)
            hist = hist + noise * (self.history_noise_m / self.stats.pos_scale)
        target = target - self._reference(hist)
        cond = (hist, batch["grasp_mask"], batch["actions"])
        pinned, known = self._pinned(hist, batch["grasp_mask"], batch["actions"])
        weight = None
        if pinned is not None:  # pinned vertices: their known target, and no weight in the loss
            target, weight = torch.where(pinned, known, target), (~pinned).to(target.dtype)
        return self.objective.loss(lambda x, t: net(x, t, *cond), target, generator, weight=weight)

    def _inputs(self, history_world, grasp, actions_world):
        """Normalised history (B, H, V, 3), grasp masks (B, F, V) on the last frame, normalised actions."""
        s = self.stats
        hist = (history_world - history_centre(history_world[:, -1], self.prior.height)) / s.pos_scale
        last = history_world[:, -1].cpu().numpy()
        g = np.asarray(grasp).reshape(len(last), -1)
        mask = torch.from_numpy(np.stack([grasp_masks(last[i], g[i], self.hand_radius_m)
                                          for i in range(len(last))])).to(hist)
        acts = actions_world / torch.as_tensor(s.action_std, dtype=hist.dtype, device=hist.device)
        return hist, mask.expand(-1, acts.shape[1], -1), acts

    def _denoiser(self, hist, mask, acts, copies: int):
        """The network as a function of (x, t) for `copies` copies of the batch. With cache_history (and a
        causal network) each distinct history is encoded once, and the action tokens made once, for all
        the calls of a sampler; otherwise every call runs every frame."""
        cond = (mask.repeat(copies, 1, 1), acts.repeat(copies, 1, 1))
        if not (self.cache_history and self.net.causal):
            rep = hist.repeat(copies, 1, 1, 1)
            return lambda x, t: self.net(x, t, rep, *cond)
        keep_freed_memory()
        # CEM candidates share one history: encode each distinct one once.
        unique, rows = torch.unique(hist.flatten(1), dim=0, return_inverse=True)
        cache = self.net.prepare(unique.unflatten(1, hist.shape[1:]), *cond, rows.repeat(copies))
        return lambda x, t: self.net.forward_cached(x, t, cache)

    @torch.no_grad()
    def predict(self, history_world, grasp, actions_world, samples: int = 1, generator=None, sample_steps=None,
                eta=None) -> torch.Tensor:
        """Future positions (S, B, F, V, 3) in metres from history (B, H, V, 3), the grasped vertex of
        each future step (B, F) (or one per window, (B,)), actions (B, F, 3)."""
        self.net.eval()
        hist, mask, acts = self._inputs(history_world, grasp, actions_world)
        b, f, v = hist.shape[0], acts.shape[1], hist.shape[2]
        pinned, known = self._pinned(hist, mask, acts)
        disp = self.objective.predict(lambda copies: self._denoiser(hist, mask, acts, copies), (b, f, v, 3), samples,
                                      sample_steps, eta, generator, hist.device,
                                      self._clip(pinned, known, samples))
        mean = torch.as_tensor(self.stats.disp_mean, dtype=disp.dtype, device=disp.device)
        std = torch.as_tensor(self.stats.disp_std, dtype=disp.dtype, device=disp.device)
        disp = (disp + self._reference(hist)) * std + mean
        if pinned is not None:  # grasped vertices move with the end effector
            disp = torch.where(pinned[None], actions_world[None, :, :, None, :].to(disp), disp)
        # Per-step displacements summed into positions, starting from the last observed frame.
        return history_world[None, :, -1:] + torch.cumsum(disp, dim=2)

    @torch.no_grad()
    def rollout(self, history_world, grasp, actions_world, commit: int | None = None, samples: int = 1,
                generator=None, **kw) -> torch.Tensor:
        """Autoregressive prediction for any horizon: predict a window, keep `commit` steps, repeat.

        history (B, H, V, 3), grasp (B, T) vertex per step, actions (B, T, 3) -> positions (S, B, T, V, 3).
        Each sample rolls out on its own predictions. The last window holds only the actions that
        remain (never invented ones); the causal network predicts its steps as a full window would.
        """
        commit = commit or self.future
        if not 1 <= commit <= self.future:
            raise ValueError(f"commit = {commit}: must be in [1, {self.future}]")
        b, horizon = actions_world.shape[:2]
        hist = history_world.repeat(samples, 1, 1, 1)
        grasp = torch.as_tensor(grasp).reshape(b, horizon).repeat(samples, 1)
        acts = actions_world.repeat(samples, 1, 1)
        out = []
        t = 0
        while t < horizon:
            f = min(self.future, horizon - t)
            pred = self.predict(hist, grasp[:, t:t + f], acts[:, t:t + f], samples=1, generator=generator, **kw)[0]
            keep = pred[:, :min(commit, f)]
            out.append(keep)
            hist = torch.cat([hist, keep], dim=1)[:, -self.history:]
            t += keep.shape[1]
        return torch.cat(out, dim=1).unflatten(0, (samples, b))
