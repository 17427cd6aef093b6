"""Template-fit perception baseline in the style of TRTM (Wang et al. 2023), with point-cloud input.

A graph network over the template mesh regresses every vertex position from the fused cloud:
a PointNet (FPS groups, max-pooled) summarises the cloud into one global code; each vertex starts
from that code and a fixed sin/cos code of its rest position, then residual graph convolutions
along the template's edges (mean over neighbours) carry the template's topology into the fit.
Trained with MSE on the same pairs, normalisation and budget as the DPM.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..data.datasets import PerceptionStats
from ..models.embeddings import mlp, sincos_3d
from ..models.point_encoder import PointCloudEncoder
from ..models.tokenizer import as_tensor, unit_template


def mean_adjacency(n_vertices: int, edges) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices (2, 2E) and values of the row-normalised adjacency of an undirected edge list."""
    e = as_tensor(edges, torch.long)
    both = torch.cat([e, e.flip(1)]).T
    deg = torch.bincount(both[0], minlength=n_vertices).clamp_min(1)
    return both, 1.0 / deg[both[0]].float()


class TemplateFitNet(nn.Module):
    """Normalised cloud (B, N, 3) -> normalised template-ordered vertices (B, V, 3)."""

    def __init__(self, template_vertices, edges, hidden: int = 128, layers: int = 4, groups: int = 64,
                 group_size: int = 32):
        super().__init__()
        verts = as_tensor(template_vertices, torch.float32)
        index, value = mean_adjacency(len(verts), edges)
        self.n_vertices = len(verts)
        self.register_buffer("adj_index", index, persistent=False)  # rebuilt from the template
        self.register_buffer("adj_value", value, persistent=False)
        self.register_buffer("rest_code", sincos_3d(unit_template(verts), hidden))
        self.encoder = PointCloudEncoder(groups, group_size, (64, hidden), hidden, pos_dim=hidden)
        self.inp = mlp([2 * hidden, hidden, hidden])
        self.convs = nn.ModuleList(mlp([2 * hidden, hidden, hidden]) for _ in range(layers))
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(layers))
        self.out = mlp([hidden, hidden, 3])

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        code = self.encoder(points).amax(dim=1)  # (B, hidden)
        b, v = points.shape[0], self.n_vertices
        h = self.inp(torch.cat([self.rest_code.expand(b, v, -1), code[:, None].expand(b, v, -1)], dim=-1))
        adj = torch.sparse_coo_tensor(self.adj_index, self.adj_value.to(h.dtype), (v, v), check_invariants=False)
        for conv, norm in zip(self.convs, self.norms):
            # Mean over mesh neighbours as one sparse product for the whole batch: (V, V) @ (V, B*C).
            agg = torch.sparse.mm(adj, h.transpose(0, 1).reshape(v, -1)).reshape(v, b, -1).transpose(0, 1)
            h = h + conv(torch.cat([norm(h), agg], dim=-1))
        return self.out(h)


class TemplateFitPredictor:
    """The template fit as a perception model: the DPM's interface (one deterministic sample)."""

    variant, stochastic = "regression", False  # one deterministic prediction

    def __init__(self, net: TemplateFitNet, stats: PerceptionStats):
        self.net, self.stats = net, stats

    def loss(self, net, batch, generator=None) -> torch.Tensor:
        return F.mse_loss(net(batch["points"]), batch["target"])

    @torch.no_grad()
    def predict(self, points_world: torch.Tensor, samples: int = 1, generator=None, **_) -> torch.Tensor:
        """Mesh vertices (1, B, V, 3) in metres for fused clouds (B, N, 3) in metres."""
        self.net.eval()
        centre = points_world.mean(dim=1, keepdim=True)
        out = self.net((points_world - centre) / self.stats.pos_scale)
        return (out * self.stats.pos_scale + centre)[None]
