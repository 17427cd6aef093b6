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
    coords = points.transpose(1, 2).contiguous()  # (B, 3, N): each step reduces over 3 rows, not a stride-3 axis
    dist = torch.full((b, m), float("inf"), device=points.device, dtype=points.dtype)
    rows = torch.arange(b, device=points.device)
    last = torch.zeros(b, dtype=torch.long, device=points.device)
    for i in range(1, n):
        d = (coords - coords[rows, :, last][:, :, None]).square_().sum(1)
        torch.minimum(dist, d, out=dist)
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
    """Points (B, N, 3) -> group tokens (B, n_groups, dim): PointNet of each KNN group plus a learned centre code.

    cover: a group also pools its Voronoi cell (the points nearer its centre than any other), so that
    every point of the cloud reaches a token whatever the sizes (KNN groups alone may miss points
    between centres).
    """

    def __init__(self, n_groups: int = 256, group_size: int = 64, hidden: tuple[int, ...] = (128, 512),
                 dim: int = 1024, pos_dim: int = 128, cover: bool = False):
        super().__init__()
        self.n_groups, self.group_size, self.cover = n_groups, group_size, bool(cover)
        self.point_mlp = nn.Sequential(mlp([3, *hidden]), nn.GELU())
        self.proj = nn.Linear(hidden[-1], dim)
        self.pos = mlp([3, pos_dim, dim])

    def group(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """The grouping of points (B, N, 3): centre indices (B, G), KNN members (B, G, K) and, with
        cover, each point's group (B, N) (None without)."""
        centre_idx = farthest_point_sample(points, self.n_groups)
        centres = gather_points(points, centre_idx)
        dist = torch.cdist(centres, points)  # (B, G, N): the KNN groups and the Voronoi cells read the same
        members = dist.topk(self.group_size, dim=-1, largest=False).indices
        return centre_idx, members, dist.argmin(dim=1) if self.cover else None

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        centre_idx, members, cell = self.group(points)
        centres = gather_points(points, centre_idx)  # (B, G, 3)
        groups = gather_points(points, members)  # (B, G, K, 3)
        # Local coordinates make the group shape code translation invariant; the centre code adds position.
        h = self.point_mlp(groups - centres[:, :, None]).amax(dim=2)
        if cell is not None:
            f = self.point_mlp(points - gather_points(centres, cell))  # (B, N, C)
            h = h.scatter_reduce(1, cell[..., None].expand_as(f), f, reduce="amax", include_self=True)
        return self.proj(h) + self.pos(centres)
