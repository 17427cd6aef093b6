"""Vertex decoder: interpolate patch tokens to vertices from their nearest rest patch centres, then an MLP."""
from __future__ import annotations

import torch
import torch.nn as nn

from .embeddings import gelu_inplace, mlp, sincos_3d
from .tokenizer import as_tensor, unit_template


def centre_weights(vertices: torch.Tensor, centres: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """For each vertex (V, 3) its k nearest centre positions (P, 3): indices (V, k) and inverse-distance weights summing to 1."""
    # Direct float64 differences: cdist's matmul path would blur the exact zero of a centre to itself.
    d = (vertices.double()[:, None] - centres.double()[None]).norm(dim=-1)
    dist, idx = d.topk(min(k, centres.shape[0]), dim=-1, largest=False)
    zero = dist <= 1e-12
    w = torch.where(zero.any(-1, keepdim=True), zero.double(), 1.0 / dist.clamp_min(1e-12))
    return idx, (w / w.sum(-1, keepdim=True)).float()


class VertexDecoder(nn.Module):
    """Patch tokens (B, P, dim) and skip features (B, V, skip_dim) -> per-vertex outputs (B, V, out_dim).

    vertex_code > 0 also hands the MLP each vertex's own identity: a fixed sin/cos code (sincos_3d) of its
    rest position on the unit-scaled template. The blend of the nearest patch tokens is nearly the same for
    the vertices of one patch, and the skip features are a function of the input (zero for the regression
    ablation's x = 0); without the code, two vertices of a patch can only move apart as far as their blend
    weights differ, and an estimate collapses patches into clumps.
    """

    def __init__(self, dim: int, skip_dim: int, hidden: tuple[int, ...] = (512, 256), out_dim: int = 3,
                 template_vertices=None, patch_centres=None, k: int = 3, vertex_code: int = 0):
        super().__init__()
        verts = as_tensor(template_vertices, torch.float32)
        self.vertex_code = int(vertex_code)
        # Persistent: a saved model carries the code its weights were trained against.
        self.register_buffer("code", sincos_3d(unit_template(verts), self.vertex_code) if self.vertex_code
                             else None)
        idx, w = centre_weights(verts, verts[as_tensor(patch_centres, torch.long)], k)
        self.register_buffer("nbr", idx)
        self.register_buffer("weight", w)
        # The same blend as a dense (V, P) matrix: one matmul instead of a (B, V, k, dim) gather.
        dense = torch.zeros(len(verts), len(patch_centres)).scatter_add_(1, idx, w)
        self.register_buffer("blend", dense, persistent=False)
        self.mlp = mlp([dim + skip_dim + self.vertex_code, *hidden, out_dim])
        # Zero output layer: the network starts by predicting exactly zero (no noise / no motion).
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)

    def interpolate(self, tokens: torch.Tensor) -> torch.Tensor:
        """Inverse-distance blend of each vertex's k nearest patch tokens: (B, P, dim) -> (B, V, dim)."""
        return torch.matmul(self.blend.to(tokens.dtype), tokens)

    def _with_code(self, vertex_feats: torch.Tensor) -> torch.Tensor:
        """The skip features (B, V, skip_dim) with each vertex's code appended (as they are without one)."""
        if self.code is None:
            return vertex_feats
        return torch.cat([vertex_feats, self.code.to(vertex_feats.dtype).expand(*vertex_feats.shape[:-1], -1)], -1)

    def forward(self, tokens: torch.Tensor, vertex_feats: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([self.interpolate(tokens), self._with_code(vertex_feats)], dim=-1))

    def forward_blend_last(self, tokens: torch.Tensor, vertex_feats: torch.Tensor) -> torch.Tensor:
        """forward with the first layer's token part (and its bias) applied to the P tokens before the
        blend (blend weights sum to 1, so the same function), instead of to the V interpolated vertices.

        The skip part is a plain matmul and the blend is added to it in place (baddbmm_): no (B, V, hidden)
        tensor is copied, neither the bias broadcast that a linear's addmm starts from nor the input that
        an out-of-place baddbmm copies into its result."""
        first, d = self.mlp[0], tokens.shape[-1]
        projected = torch.addmm(first.bias, tokens.flatten(0, 1), first.weight[:, :d].T)  # (B * P, hidden)
        h = torch.matmul(self._with_code(vertex_feats), first.weight[:, d:].T)
        h.baddbmm_(self.blend.to(tokens.dtype).expand(tokens.shape[0], -1, -1), projected.view(*tokens.shape[:-1], -1))
        return self._tail(h)

    def _tail(self, h: torch.Tensor) -> torch.Tensor:
        """The MLP after its first linear layer, on pre-activations h (B, V, hidden) that nothing else holds:
        activations in place, and a narrow output layer as (out, in) @ h^T, a wide matmul rather than a
        tall one with few columns (its result a transposed view: same values, other strides)."""
        layers = list(self.mlp[1:])
        for i, layer in enumerate(layers):
            if isinstance(layer, nn.GELU) and layer.approximate == "none":
                h = gelu_inplace(h)
            elif isinstance(layer, nn.Linear) and i == len(layers) - 1 and layer.out_features < 8:
                flat = h.flatten(0, -2)
                h = torch.addmm(layer.bias[:, None], layer.weight, flat.T).T.view(*h.shape[:-1], -1)
            else:
                h = layer(h)
        return h
