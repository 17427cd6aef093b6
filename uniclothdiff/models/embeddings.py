"""Fixed and learned embeddings: diffusion timesteps, 3-D positions and robot actions."""
from __future__ import annotations

import math

import torch
import torch.nn as nn


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding (B,) -> (B, dim) of (possibly fractional) diffusion timesteps, as in DiT."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


def sincos_3d(xyz: torch.Tensor, dim: int, max_freq: float = 100.0) -> torch.Tensor:
    """Fixed sin/cos code (..., 3) -> (..., dim): dim // 6 geometric frequencies pi * max_freq^(i/n) per axis.

    Frequencies suit unit-scale coordinates: the lowest (pi) separates the two ends of the
    object, the highest resolves ~1/100 of it. Leftover channels (dim % 6) are zero.
    """
    n = dim // 6
    freqs = math.pi * max_freq ** (torch.arange(n, dtype=torch.float32, device=xyz.device) / max(n, 1))
    args = (xyz.float()[..., :, None] * freqs).flatten(-2)  # (..., 3n), axis-major
    emb = torch.cat([torch.sin(args), torch.cos(args)], dim=-1)
    pad = dim - emb.shape[-1]
    if pad:
        emb = torch.cat([emb, emb.new_zeros(*emb.shape[:-1], pad)], dim=-1)
    return emb


def gelu_inplace(x: torch.Tensor) -> torch.Tensor:
    """nn.GELU() (exact, erf) of x, written into x: for inference on a tensor nothing else holds, where it
    saves the allocation and a pass over memory of the out-of-place op (same values)."""
    return torch.ops.aten.gelu_(x)


def mlp(sizes: list[int], act=nn.GELU) -> nn.Sequential:
    """Linear layers through `sizes` with `act` between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(act())
    return nn.Sequential(*layers)


class TimestepEmbedder(nn.Module):
    """Diffusion timestep -> conditioning vector c (B, dim): sinusoid then a 2-layer SiLU MLP (DiT)."""

    def __init__(self, dim: int, freq_dim: int = 256):
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = mlp([freq_dim, dim, dim], act=nn.SiLU)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.mlp(timestep_embedding(t, self.freq_dim))


class FourierActionEmbedding(nn.Module):
    """Actions (B, F, 3) -> tokens (B, F, out_dim) via per-axis Fourier features f_d = 100^(d/n_freq) and an MLP."""

    def __init__(self, n_freq: int = 8, hidden: tuple[int, ...] = (512, 512), out_dim: int = 1024):
        super().__init__()
        self.register_buffer("freqs", 100.0 ** (torch.arange(n_freq, dtype=torch.float32) / n_freq))
        self.mlp = mlp([3 + 6 * n_freq, *hidden, out_dim])

    def features(self, a: torch.Tensor) -> torch.Tensor:
        """The raw action and sin/cos(2 pi f_d a) of each axis: (..., 3) -> (..., 3 + 6 n_freq)."""
        args = (2 * math.pi * a[..., :, None] * self.freqs).flatten(-2)
        return torch.cat([a, torch.sin(args), torch.cos(args)], dim=-1)

    def forward(self, actions: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.features(actions))
