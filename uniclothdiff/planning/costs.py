"""Planning costs on predicted final states: weighted vertex MSE + Chamfer to the goal + action smoothness
(+ optionally the spread of the predicted states over diffusion samples). Units: m^2, m, m^2."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..metrics import chamfer_many_m


@dataclass(frozen=True)
class CostWeights:
    mse: float
    chamfer: float
    smoothness: float
    spread: float  # uncertainty-aware planning: penalise sample spread of the final state (m^2); 0: off


def plan_costs(final_samples: np.ndarray, goal: np.ndarray, actions: np.ndarray, weights: CostWeights,
               vertex_weights: np.ndarray | None = None) -> np.ndarray:
    """Cost (N,) of N candidate action sequences from their predicted final states (S, N, V, 3)."""
    x = torch.from_numpy(np.asarray(final_samples, dtype=np.float64))
    g = torch.from_numpy(np.asarray(goal, dtype=np.float64))
    mean = x.mean(dim=0)
    w = torch.ones(g.shape[0], dtype=x.dtype) if vertex_weights is None else torch.as_tensor(vertex_weights, dtype=x.dtype)
    mse = (((mean - g) ** 2).sum(-1) * w).sum(-1) / w.sum()
    cost = weights.mse * mse + weights.chamfer * torch.from_numpy(chamfer_many_m(mean.numpy(), goal))
    a = torch.from_numpy(np.asarray(actions, dtype=np.float64))
    if a.shape[1] > 1:
        cost = cost + weights.smoothness * ((a[:, 1:] - a[:, :-1]) ** 2).sum(dim=(1, 2))
    if weights.spread and x.shape[0] > 1:
        cost = cost + weights.spread * x.var(dim=0, unbiased=False).sum(-1).mean(-1)
    return cost.numpy()
