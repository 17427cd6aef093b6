"""AdaLN-zero transformer blocks: spatial (self + cross attention + MLP) and temporal attention."""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .embeddings import mlp


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """AdaLN affine: x * (1 + scale) + shift, with (B, dim) shift/scale broadcast over tokens."""
    return x * (1 + scale[:, None]) + shift[:, None]


def adaln(dim: int, n: int) -> nn.Sequential:
    """c (B, dim) -> n * dim modulation values; zero-initialised so every gate starts closed (adaLN-zero)."""
    lin = nn.Linear(dim, n * dim)
    nn.init.zeros_(lin.weight)
    nn.init.zeros_(lin.bias)
    return nn.Sequential(nn.SiLU(), lin)


class Attention(nn.Module):
    """Multi-head attention of x (B, L, dim) over itself, or over kv (B, M, kv_dim) when given."""

    def __init__(self, dim: int, heads: int, kv_dim: int | None = None, dropout: float = 0.0):
        super().__init__()
        if dim % heads:
            raise ValueError(f"Attention: dim {dim} is not divisible by heads {heads}")
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(kv_dim or dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, kv: torch.Tensor | None = None, mask: torch.Tensor | None = None) -> torch.Tensor:
        """mask: bool, True where a query may attend a key, broadcast to (B, heads, L, M)."""
        b, n, d = x.shape
        k, v = self.kv(x if kv is None else kv).chunk(2, dim=-1)
        q, k, v = (t.unflatten(-1, (self.heads, -1)).transpose(1, 2) for t in (self.q(x), k, v))
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0)
        return self.proj(y.transpose(1, 2).reshape(b, n, d))

    def heads_of(self, t: torch.Tensor) -> torch.Tensor:
        """(B, L, dim) -> (B, heads, L, dim / heads)."""
        return t.unflatten(-1, (self.heads, -1)).transpose(1, 2)

    def keys_values(self, kv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys and values (B, heads, M, dim / heads) of tokens kv (B, M, kv_dim): made once for tokens
        that several calls attend (attend)."""
        k, v = self.kv(kv).chunk(2, dim=-1)
        return self.heads_of(k), self.heads_of(v)

    def attend(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None = None):
        """forward of x (B, L, dim) over keys and values that keys_values made (inference: no dropout).

        Plain matmul-softmax-matmul with the scores transposed (keys, queries), so that the softmax runs
        along the longer axis: for the DDM's short sequences (a few frames or cond tokens, a few dozen
        patches) it costs a fraction of the fused kernel's time on a CPU, and gives the same result to
        float rounding."""
        b, n, d = x.shape
        q = self.heads_of(self.q(x))
        s = torch.matmul(k, q.transpose(-1, -2)).mul_(q.shape[-1] ** -0.5)  # (B, heads, M, L)
        if mask is not None:
            s = s.masked_fill_(~mask.transpose(-1, -2), float("-inf"))
        y = torch.matmul(s.softmax(dim=-2).transpose(-1, -2), v)
        return self.proj(y.transpose(1, 2).reshape(b, n, d))


class TransformerBlock(nn.Module):
    """DiT block with cross-attention: x (B, L, dim), c (B, dim), cond (B, M, cond_dim) | None -> (B, L, dim).

    Identity at initialisation: all three residual gates come from a zero-initialised linear.
    """

    def __init__(self, dim: int, heads: int, cond_dim: int | None, mlp_ratio: float = 4.0,
                 dropout: float = 0.0, eps: float = 1e-5):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=eps)
        self.attn = Attention(dim, heads, dropout=dropout)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=eps)
        self.cross = Attention(dim, heads, kv_dim=cond_dim, dropout=dropout) if cond_dim else None
        self.norm3 = nn.LayerNorm(dim, elementwise_affine=False, eps=eps)
        self.mlp = nn.Sequential(mlp([dim, int(dim * mlp_ratio), dim]), nn.Dropout(dropout))
        self.ada = adaln(dim, 9)

    def forward(self, x: torch.Tensor, c: torch.Tensor, cond: torch.Tensor | None = None,
                cond_mask: torch.Tensor | None = None) -> torch.Tensor:
        """cond_mask: bool (B, 1, 1, M), the cond tokens each item may attend (None: all)."""
        s1, sc1, g1, s2, sc2, g2, s3, sc3, g3 = self.ada(c).chunk(9, dim=-1)
        x = x + g1[:, None] * self.attn(modulate(self.norm1(x), s1, sc1))
        if cond is not None:
            if self.cross is None:
                raise ValueError("TransformerBlock: got cond tokens but was built with cond_dim=None")
            x = x + g2[:, None] * self.cross(modulate(self.norm2(x), s2, sc2), cond, cond_mask)
        return x + g3[:, None] * self.mlp(modulate(self.norm3(x), s3, sc3))

    def forward_frames(self, x: torch.Tensor, c: torch.Tensor, cross_kv: tuple[torch.Tensor, torch.Tensor],
                       cross_mask: torch.Tensor | None = None) -> torch.Tensor:
        """forward of every frame of x (B, F, P, dim) as its own item, all frames of an item with the
        item's c (B, dim) and cond tokens, whose keys and values cross_kv (B, heads, M, dim / heads) the
        cross-attention's keys_values made once; cross_mask (F * P, M): the tokens each frame's patches
        may attend. Inference only (no dropout)."""
        b, f, p, d = x.shape
        s1, sc1, g1, s2, sc2, g2, s3, sc3, g3 = self.ada(c)[:, None, None].chunk(9, dim=-1)  # (B, 1, 1, dim)
        h = (self.norm1(x) * (1 + sc1) + s1).flatten(0, 1)  # (B * F, P, dim): attention within each frame
        x = x + g1 * self.attn.attend(h, *self.attn.keys_values(h)).view(b, f, p, d)
        h = (self.norm2(x) * (1 + sc2) + s2).flatten(1, 2)  # (B, F * P, dim): an item's frames share its cond
        x = x + g2 * self.cross.attend(h, *cross_kv, cross_mask).view(b, f, p, d)
        return x + g3 * self.mlp(self.norm3(x) * (1 + sc3) + s3)


class TemporalAttention(nn.Module):
    """AdaLN-zero gated self-attention across frames of each patch: x (B, T, P, dim), c (B, dim) or per frame
    (B, T, dim) -> same shape.

    A causal network encodes its history once (past_keys_values: the history frames' keys and values)
    and runs the future frames alone against it (forward_past).
    """

    def __init__(self, dim: int, heads: int, dropout: float = 0.0, eps: float = 1e-5):
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False, eps=eps)
        self.attn = Attention(dim, heads, dropout=dropout)
        self.ada = adaln(dim, 3)

    def _modulation(self, c: torch.Tensor):
        c = c[:, None] if c.dim() == 2 else c
        return (m[:, :, None] for m in self.ada(c).chunk(3, dim=-1))  # each (B, T or 1, 1, dim)

    def keys_of(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """The modulated tokens (B, T, P, dim) that attention reads keys and values from."""
        shift, scale, _ = self._modulation(c)
        return self.norm(x) * (1 + scale) + shift

    def forward(self, x: torch.Tensor, c: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """mask: bool (T, T), True where frame i may attend frame j (None: every frame)."""
        b, t, p, d = x.shape
        shift, scale, gate = self._modulation(c)
        h = self.norm(x) * (1 + scale) + shift
        # Patches become the batch so attention runs over the frames of each patch.
        q = h.transpose(1, 2).reshape(b * p, t, d)
        h = self.attn(q, mask=mask).reshape(b, p, t, d).transpose(1, 2)
        return x + gate * h

    def past_keys_values(self, x: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys and values (B, P, heads, T, dim / heads) of earlier frames x (B, T, P, dim) with their c,
        made once; forward_past attends them."""
        b, t, p, d = x.shape
        k, v = self.attn.keys_values(self.keys_of(x, c).transpose(1, 2).reshape(b * p, t, d))
        return k.unflatten(0, (b, p)), v.unflatten(0, (b, p))

    def forward_past(self, x: torch.Tensor, c: torch.Tensor, mask: torch.Tensor,
                     past: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        """The T frames of x attending Tp earlier frames besides themselves, given by the keys and values
        that past_keys_values made of them; mask: bool (T, Tp + T). Inference only (no dropout)."""
        b, t, p, d = x.shape
        shift, scale, gate = self._modulation(c)
        q = (self.norm(x) * (1 + scale) + shift).transpose(1, 2).reshape(b * p, t, d)
        k, v = self.attn.keys_values(q)
        k = torch.cat([past[0].flatten(0, 1), k], dim=2)
        v = torch.cat([past[1].flatten(0, 1), v], dim=2)
        h = self.attn.attend(q, k, v, mask).reshape(b, p, t, d).transpose(1, 2)
        return x + gate * h
