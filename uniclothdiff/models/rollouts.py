"""Dynamics models behind one call, for evaluation and planning alike:

    predict(histories (B, H, V, 3), grasp (B, T), actions (B, T, 3)) -> states (S, B, T, V, 3)

numpy in and out, metres; S samples (1 for deterministic models). Any learned model with a
`rollout` (DDM, regression Transformer, GNN) fits behind it (LearnedDynamics), as does the analytical
simulator (baselines.analytical.AnalyticalDynamics, kept apart so that this module imports no simulator:
the serving path uses LearnedDynamics). no_motion and constant_velocity are the reference rows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .. import seeds


@dataclass
class LearnedDynamics:
    """A trained DDM, regression Transformer or GNN (a dynamics predictor: train/saved.load_predictor)."""

    predictor: object
    samples: int = 1
    commit: int | None = None
    seed: int = 0
    sample_steps: int | None = None  # DDIM steps of a diffusion model (None: its own default)
    batch: int = 64

    @property
    def history(self) -> int:
        return self.predictor.history

    calls: int = 0  # each call draws fresh noise: seed + number of earlier calls (deterministic per instance)

    def __call__(self, histories, grasp, actions) -> np.ndarray:
        p = self.predictor
        g = torch.Generator().manual_seed(seeds.rollout(self.seed, self.calls))
        self.calls += 1
        s = self.samples if p.stochastic else 1
        # The study's commit (ddm.commit) is for every windowed model: at most its window (a GNN steps singly).
        kw = {"commit": min(self.commit, p.future)} if self.commit else {}
        if p.stochastic:
            kw["sample_steps"] = self.sample_steps
        h = self.history
        out = []
        for a in range(0, len(histories), self.batch):
            hist = torch.from_numpy(np.ascontiguousarray(histories[a:a + self.batch, -h:], dtype=np.float32))
            out.append(p.rollout(hist, torch.as_tensor(np.asarray(grasp[a:a + self.batch]), dtype=torch.long),
                                 torch.from_numpy(np.ascontiguousarray(actions[a:a + self.batch], dtype=np.float32)),
                                 samples=s, generator=g, **kw).numpy())
        return np.concatenate(out, axis=1)


def no_motion(histories, grasp, actions) -> np.ndarray:
    """Reference model: the cloth stays where it was last seen."""
    return np.repeat(np.asarray(histories)[:, -1:], np.asarray(actions).shape[1], axis=1)[None]


def constant_velocity(histories, grasp, actions) -> np.ndarray:
    """Reference model: every vertex keeps its last per-step displacement."""
    h = np.asarray(histories)
    steps = np.arange(1, np.asarray(actions).shape[1] + 1)[None, :, None, None]
    return (h[:, -1:] + steps * (h[:, -1:] - h[:, -2:-1]))[None]
