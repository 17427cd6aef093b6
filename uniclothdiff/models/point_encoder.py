"""Point-cloud encoder: FPS centres, KNN groups and a mini PointNet per group (Point-MAE style)."""
from __future__ import annotations

import torch
import torch.nn as nn

from .embeddings import mlp


@torch.no_grad()
def farthest_point_sample(points: torch.Tensor, n: int) -> torch.Tensor:
    """Batched farthest point sampling (B, N, 3) -> (B, n) indices, deterministic: starts at index 0."""
    b, m, _ = points.shape
    if n > m:
        raise ValueError(f"farthest_point_sample: asked for {n} samples from {m} points")
    idx = torch.zeros(b, n, dtype=torch.long, device=points.device)
    dist = torch.full((b, m), float("inf"), device=points.device, dtype=points.dtype)
    rows = torch.arange(b, device=points.device)
    last = torch.zeros(b, dtype=torch.long, device=points.device)
    for i in range(1, n):
        d = (points - points[rows, last][:, None]).square().sum(-1)
        dist = torch.minimum(dist, d)
        last = dist.argmax(-1)
        idx[:, i] = last
    return idx


def knn(query: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices (B, M, k) of the k points (B, N, 3) nearest each query (B, M, 3), nearest first."""
    return torch.cdist(query, points).topk(k, dim=-1, largest=False).indices


def gather_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """points (B, N, C) indexed by idx (B, ...) -> (B, ..., C)."""
    b = points.shape[0]
    flat = idx.reshape(b, -1)
    out = points.gather(1, flat[..., None].expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


class PointCloudEncoder(nn.Module):
    """Points (B, N, 3) -> group tokens (B, n_groups, dim): PointNet of each KNN group plus a learned centre code."""

    def __init__(self, n_groups: int = 256, group_size: int = 64, hidden: tuple[int, ...] = (128, 512),
                 dim: int = 1024, pos_dim: int = 128):
        super().__init__()
        self.n_groups, self.group_size = n_groups, group_size
        self.point_mlp = nn.Sequential(mlp([3, *hidden]), nn.GELU())
        self.proj = nn.Linear(hidden[-1], dim)
        self.pos = mlp([3, pos_dim, dim])

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        centres = gather_points(points, farthest_point_sample(points, self.n_groups))  # (B, G, 3)
        groups = gather_points(points, knn(centres, points, self.group_size))  # (B, G, K, 3)
        # Local coordinates make the group shape code translation invariant; the centre code adds position.
        h = self.point_mlp(groups - centres[:, :, None]).amax(dim=2)
        return self.proj(h) + self.pos(centres)
