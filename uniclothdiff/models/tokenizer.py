"""Mesh tokenizer: per-vertex PointNet features max-pooled over each template patch."""
from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from .embeddings import gelu_inplace, mlp, sincos_3d


def as_tensor(a, dtype) -> torch.Tensor:
    """A detached copy of an array-like (numpy or torch) as a torch tensor of `dtype`."""
    if isinstance(a, torch.Tensor):
        return a.detach().clone().to(dtype)
    return torch.tensor(np.array(a), dtype=dtype)  # np.array copies: templates are read-only arrays


def unit_template(vertices: torch.Tensor) -> torch.Tensor:
    """Rest vertices centred on their mean and scaled to unit radius, so codes do not depend on garment size."""
    v = vertices - vertices.mean(0)
    return v / v.norm(dim=-1).max().clamp_min(1e-12)


class MeshTokenizer(nn.Module):
    """Per-vertex features (B, V, in_dim) -> patch tokens (B, P, dim) and per-vertex skip features (B, V, hidden)."""

    def __init__(self, in_dim: int, hidden: int, dim: int, template_vertices, patch_of_vertex, patch_centres):
        super().__init__()
        verts = unit_template(as_tensor(template_vertices, torch.float32))
        patch = as_tensor(patch_of_vertex, torch.long)
        centres = as_tensor(patch_centres, torch.long)
        self.n_patches = int(centres.shape[0])
        self.register_buffer("patch_of_vertex", patch)
        # Rest offset from the patch centre tells the shared MLP where in its patch a vertex sits.
        self.register_buffer("offset", verts - verts[centres[patch]])
        self.register_buffer("centre_code", sincos_3d(verts[centres], dim))
        # Each patch's vertices (P, K), a short patch padded with its first vertex again (a max is
        # unchanged by a repeat): the inference path pools with one gather and a max over K.
        members = [torch.nonzero(patch == i).flatten() for i in range(self.n_patches)]
        k = max(len(m) for m in members)
        padded = (torch.stack([torch.cat([m, m[:1].expand(k - len(m))]) for m in members])
                  if all(len(m) for m in members) else None)  # an empty patch pools to 0: scatter only
        self.register_buffer("members", padded, persistent=False)
        self.point_mlp = nn.Sequential(mlp([in_dim + 3, hidden, hidden]), nn.GELU())
        self.proj = nn.Linear(hidden, dim)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, v, _ = features.shape
        offset = self.offset.to(features.dtype).expand(b, v, 3)
        return self._pool(self.point_mlp(torch.cat([features, offset], dim=-1)))  # (B, V, hidden)

    def first_layer_fixed(self, features: torch.Tensor, varying: slice) -> torch.Tensor:
        """The point MLP's first linear layer (B, V, hidden) on features whose `varying` columns are taken
        as zero, with the offsets: made once, then forward_varying adds what the varying columns give.
        The varying columns' weights are zeroed instead of the features, and the offsets' part (the same
        for every item) is one (V, hidden) term broadcast over the batch: no copy of the features."""
        first, n = self.point_mlp[0][0], features.shape[-1]
        weight = first.weight[:, :n].clone()
        weight[:, varying] = 0
        per_vertex = torch.addmm(first.bias, self.offset.to(features.dtype), first.weight[:, n:].T)  # (V, hidden)
        return torch.matmul(features, weight.T).add_(per_vertex)

    def forward_varying(self, fixed: torch.Tensor, values: torch.Tensor, varying: slice):
        """forward of the features that first_layer_fixed made `fixed` of, with `values` in the varying columns.
        Inference only: the activations run in place on the tensors this call made (gelu_inplace)."""
        first, second = self.point_mlp[0][0], self.point_mlp[0][2]
        h = torch.addmm(fixed.flatten(0, 1), values.flatten(0, 1), first.weight[:, varying].T)
        h = gelu_inplace(torch.addmm(second.bias, gelu_inplace(h), second.weight.T))
        return self._pool(h.view(*fixed.shape[:-1], -1), gather=True)

    def _pool(self, h: torch.Tensor, gather: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Patch tokens from per-vertex features h (B, V, hidden) and h. gather: the max over each patch's
        members (a gather, then a max over K), the same values as the scatter's, at a fraction of its cost."""
        b = h.shape[0]
        if gather and self.members is not None:
            pooled = h.index_select(1, self.members.flatten()).unflatten(1, self.members.shape).amax(dim=2)
        else:
            index = self.patch_of_vertex[None, :, None].expand_as(h)
            # include_self=False makes the max depend only on the patch's vertices, in any order.
            pooled = h.new_zeros(b, self.n_patches, h.shape[-1]).scatter_reduce(1, index, h, "amax",
                                                                                 include_self=False)
        return self.proj(pooled) + self.centre_code, h
