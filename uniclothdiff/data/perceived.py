"""Histories as the robot has them: the DPM's errors on fused episode frames, added to training windows.

A robot hands a dynamics model the DPM's estimates of its last frames, never the simulator's states. The
train stages of every dynamics model (DDM, its regression ablation, the GNN) estimate the first frames of
each training episode from its fused observations (train/perceived.py); the estimate minus the truth is one
error history (H, V, 3): spatially correlated within a frame, and correlated across frames as the DPM's
errors on consecutive observations are. PerceivedErrors adds, to a share of the windows of each batch, one
such history drawn from the training episodes' pool, and moves the first target so that the model predicts
the true future from the perceived last frame: it can learn to correct the state it is handed.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch


@dataclass(frozen=True)
class PerceivedErrors:
    """A pool of error histories (N, H, V, 3) in metres, applied to a share of each batch's windows.

    height: whether the windows keep absolute heights (data.datasets.history_centre): the perceived history
    is then re-centred in x-y only on its own last frame, as inference centres it.
    """

    errors: np.ndarray
    share: float
    height: bool

    def __post_init__(self):
        if not 0.0 <= self.share <= 1.0:
            raise ValueError(f"perceived_share = {self.share}: must be in [0, 1]")
        if self.errors.ndim != 4 or self.errors.shape[-1] != 3 or not len(self.errors):
            raise ValueError(f"perceived errors: expected (N, H, V, 3) with N >= 1, got {self.errors.shape}")

        # The pool as a tensor once (not per batch), in the dtype the windows have.
        object.__setattr__(self, "_pool", torch.from_numpy(np.ascontiguousarray(self.errors, np.float32)))

    def __bool__(self):
        return self.share > 0

    def widened(self, stats):
        """Dynamics statistics whose clip range (target_lo / target_hi) also holds the first targets of
        perceived windows (each shifted by minus the last frame's error, in disp_std units)."""
        if stats.target_lo is None:
            return stats
        shift = -self.errors[:, -1].reshape(-1, 3) / np.asarray(stats.disp_std)
        return replace(stats, target_lo=np.minimum(stats.target_lo, stats.target_lo + shift.min(0)),
                       target_hi=np.maximum(stats.target_hi, stats.target_hi + shift.max(0)))

    def __call__(self, batch: dict, stats, generator=None) -> dict:
        """A batch of normalised windows {history (B, H, V, 3), target (B, F, V, 3), ...} -> a copy whose
        drawn windows carry a perceived history and the target from its last frame."""
        hist, target = batch["history"], batch["target"]
        b, h = hist.shape[:2]
        if self.errors.shape[1] < h or self.errors.shape[2] != hist.shape[2]:
            raise ValueError(f"perceived errors {self.errors.shape[1:3]} (frames, vertices) do not cover windows "
                             f"of {h} frames and {hist.shape[2]} vertices")
        kw = dict(generator=generator, device=hist.device)
        use = (torch.rand(b, **kw) < self.share).to(hist.dtype)
        pick = torch.randint(len(self.errors), (b,), **kw)
        err = self._pool[pick, -h:].to(hist) * use[:, None, None, None]  # (B, H, V, 3) m
        shift = err[:, -1].mean(dim=1)  # the perceived last frame's centroid moves by this
        if self.height:
            shift = torch.cat([shift[:, :2], torch.zeros_like(shift[:, 2:])], dim=1)
        noisy = hist + (err - shift[:, None, None]) / stats.pos_scale
        std = torch.as_tensor(np.asarray(stats.disp_std), dtype=hist.dtype, device=hist.device)
        first = target[:, :1] - err[:, -1:] / std  # true next state minus the perceived last one
        return {**batch, "history": noisy, "target": torch.cat([first, target[:, 1:]], dim=1)}
