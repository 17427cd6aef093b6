"""DPM and DDM: a network plus how it is trained and sampled (diffusion or the regression ablation).

The networks (networks.py) know nothing of noise schedules; these classes hold the schedule, the
normalisation statistics and the variant, give the training loss, and turn world-frame inputs into
world-frame predictions (several samples each for the diffusion variant).
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from ..data.datasets import DynamicsStats, PerceptionStats, grasp_mask
from .diffusion import NoiseSchedule, ddim_sample, ddpm_sample, diffusion_loss

VARIANTS = ("diffusion", "regression")
REGRESSION_LOSSES = {"mse": F.mse_loss, "l1": F.l1_loss}  # params: dpm/ddm.regression.loss


def _check_variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise ValueError(f"variant = {variant!r}: must be one of {VARIANTS}")
    return variant


def _regression_loss(name: str):
    if name not in REGRESSION_LOSSES:
        raise ValueError(f"regression loss = {name!r}: must be one of {sorted(REGRESSION_LOSSES)}")
    return REGRESSION_LOSSES[name]


# Targets are normalised to unit spread; at the noisiest steps x0 = (x_t - sqrt(1-abar) eps) / sqrt(abar)
# divides by ~0, so the predicted x0 is clamped to a range no real target leaves.
CLIP_X0 = 3.0


def _sample(eps_fn, schedule, shape, sample_steps, eta, generator, device):
    if sample_steps >= schedule.steps and eta == 1.0:
        return ddpm_sample(eps_fn, schedule, shape, generator=generator, device=device, clip_x0=CLIP_X0)
    return ddim_sample(eps_fn, schedule, shape, steps=sample_steps, eta=eta, generator=generator, device=device,
                       clip_x0=CLIP_X0)


class PerceptionPredictor:
    """The DPM (or its regression ablation): fused point cloud -> template-ordered mesh."""

    def __init__(self, net, variant: str, stats: PerceptionStats, diffusion_steps: int = 100,
                 schedule: str = "cosine", sample_steps: int = 10, eta: float = 0.0, regression_loss: str = "mse"):
        self.net, self.variant, self.stats = net, _check_variant(variant), stats
        self.schedule = NoiseSchedule(diffusion_steps, schedule)
        self.sample_steps, self.eta = sample_steps, eta
        self.regression_loss = _regression_loss(regression_loss)

    def loss(self, net, batch, generator=None) -> torch.Tensor:
        """Training loss of one batch (epsilon MSE for diffusion, the regression loss on the target otherwise)."""
        points, target = batch["points"], batch["target"]
        if self.variant == "regression":
            zeros = torch.zeros_like(target)
            return self.regression_loss(net(zeros, torch.zeros(len(target), device=target.device), points), target)
        return diffusion_loss(lambda x, t: net(x, t, points), self.schedule, target, generator)

    @torch.no_grad()
    def predict(self, points_world: torch.Tensor, samples: int = 1, generator=None, sample_steps=None,
                eta=None) -> torch.Tensor:
        """Mesh vertices (S, B, V, 3) in metres for fused clouds (B, N, 3) in metres."""
        self.net.eval()
        centre = points_world.mean(dim=1, keepdim=True)
        pts = (points_world - centre) / self.stats.pos_scale
        b, v = pts.shape[0], self.net.tokenizer.patch_of_vertex.shape[0]
        if self.variant == "regression":
            out = self.net(pts.new_zeros(b, v, 3), pts.new_zeros(b), pts)[None]
        else:
            rep = pts.repeat(samples, 1, 1)
            eps_fn = lambda x, t: self.net(x, t, rep)  # noqa: E731
            out = _sample(eps_fn, self.schedule, (samples * b, v, 3), sample_steps or self.sample_steps,
                          self.eta if eta is None else eta, generator, pts.device).unflatten(0, (samples, b))
        return out * self.stats.pos_scale + centre[None]


@torch.no_grad()
def estimate(perception, observation_points: np.ndarray, seed: int) -> np.ndarray:
    """One mesh estimate (V, 3) of a fused cloud (first sample for a diffusion model), as the closed-loop
    trials and the service make it."""
    g = torch.Generator().manual_seed(seed)
    points = torch.from_numpy(observation_points[None].astype(np.float32))
    return perception.predict(points, generator=g)[0, 0].numpy()


class DynamicsPredictor:
    """The DDM (or its regression ablation): history + grasp + actions -> future meshes."""

    def __init__(self, net, variant: str, stats: DynamicsStats, diffusion_steps: int = 100,
                 schedule: str = "cosine", sample_steps: int = 10, eta: float = 0.0, hand_radius_m: float = 0.0,
                 regression_loss: str = "mse"):
        self.net, self.variant, self.stats = net, _check_variant(variant), stats
        self.schedule = NoiseSchedule(diffusion_steps, schedule)
        self.sample_steps, self.eta, self.hand_radius_m = sample_steps, eta, hand_radius_m
        self.regression_loss = _regression_loss(regression_loss)

    @property
    def history(self) -> int:
        return self.net.n_history

    @property
    def future(self) -> int:
        return self.net.n_future

    def loss(self, net, batch, generator=None) -> torch.Tensor:
        """Training loss of one batch of windows."""
        target = batch["target"]
        cond = (batch["history"], batch["grasp_mask"], batch["actions"])
        if self.variant == "regression":
            return self.regression_loss(net(torch.zeros_like(target), target.new_zeros(len(target)), *cond), target)
        return diffusion_loss(lambda x, t: net(x, t, *cond), self.schedule, target, generator)

    def _inputs(self, history_world, grasp, actions_world):
        s = self.stats
        centre = history_world[:, -1].mean(dim=1, keepdim=True)[:, None]
        hist = (history_world - centre) / s.pos_scale
        last = history_world[:, -1].cpu().numpy()
        mask = torch.from_numpy(np.stack([grasp_mask(last[i], int(grasp[i]), self.hand_radius_m)
                                          for i in range(len(last))])).to(hist)
        acts = actions_world / torch.as_tensor(s.action_std, dtype=hist.dtype, device=hist.device)
        return hist, mask, acts

    @torch.no_grad()
    def predict(self, history_world, grasp, actions_world, samples: int = 1, generator=None, sample_steps=None,
                eta=None) -> torch.Tensor:
        """Future positions (S, B, F, V, 3) in metres from history (B, H, V, 3), grasp vertex (B,), actions (B, F, 3)."""
        self.net.eval()
        hist, mask, acts = self._inputs(history_world, grasp, actions_world)
        b, f, v = hist.shape[0], acts.shape[1], hist.shape[2]
        if self.variant == "regression":
            disp = self.net(hist.new_zeros(b, f, v, 3), hist.new_zeros(b), hist, mask, acts)[None]
        else:
            cond = (hist.repeat(samples, 1, 1, 1), mask.repeat(samples, 1), acts.repeat(samples, 1, 1))
            eps_fn = lambda x, t: self.net(x, t, *cond)  # noqa: E731
            disp = _sample(eps_fn, self.schedule, (samples * b, f, v, 3), sample_steps or self.sample_steps,
                           self.eta if eta is None else eta, generator, hist.device).unflatten(0, (samples, b))
        mean = torch.as_tensor(self.stats.disp_mean, dtype=disp.dtype, device=disp.device)
        std = torch.as_tensor(self.stats.disp_std, dtype=disp.dtype, device=disp.device)
        disp = disp * std + mean
        # Per-step displacements summed into positions, starting from the last observed frame.
        return history_world[None, :, -1:] + torch.cumsum(disp, dim=2)

    @torch.no_grad()
    def rollout(self, history_world, grasp, actions_world, commit: int | None = None, samples: int = 1,
                generator=None, **kw) -> torch.Tensor:
        """Autoregressive prediction for any horizon: predict F, keep `commit` steps, repeat.

        history (B, H, V, 3), grasp (B, T) vertex per step, actions (B, T, 3) -> positions (S, B, T, V, 3).
        Each sample rolls out on its own predictions.
        """
        commit = commit or self.future
        if not 1 <= commit <= self.future:
            raise ValueError(f"commit = {commit}: must be in [1, {self.future}]")
        b, horizon = actions_world.shape[:2]
        hist = history_world.repeat(samples, 1, 1, 1)
        grasp = torch.as_tensor(grasp).repeat(samples, 1)
        acts = actions_world.repeat(samples, 1, 1)
        out = []
        t = 0
        while t < horizon:
            chunk = acts[:, t:t + self.future]
            pad = self.future - chunk.shape[1]
            if pad:  # the network is built for F future steps: pad the tail with zero motion
                chunk = torch.cat([chunk, chunk.new_zeros(chunk.shape[0], pad, 3)], dim=1)
            pred = self.predict(hist, grasp[:, t], chunk, samples=1, generator=generator, **kw)[0]
            keep = pred[:, :min(commit, horizon - t)]
            out.append(keep)
            hist = torch.cat([hist, keep], dim=1)[:, -self.history:]
            t += keep.shape[1]
        return torch.cat(out, dim=1).unflatten(0, (samples, b))
