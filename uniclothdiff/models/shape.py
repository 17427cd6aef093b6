"""A mesh's shape: each edge's length against its rest length, as a measure (edge_ratios, outside_share:
the validation of training and the evaluation's plausibility) and as a term of the training objective
(EdgeLengthLoss).

The per-vertex squared error cannot tell a mesh from a clump of vertices near the right surface in the
wrong order; its edges can. The DPM and its regression ablation both add the term (weight
dpm.shape.edge_weight), the diffusion variant on its x0 estimate.
"""
from __future__ import annotations

import numpy as np
import torch

# The plausible range of an edge's length over its rest length: outside it, the edge has collapsed or torn.
EDGE_RATIO_RANGE = (0.5, 1.25)


def rest_lengths(rest_vertices, edges) -> np.ndarray:
    """(E,) length of every edge (E, 2) in the rest mesh (V, 3)."""
    v, e = np.asarray(rest_vertices, np.float64), np.asarray(edges)
    return np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=-1)


def edge_ratios(meshes, rest_vertices, edges) -> np.ndarray:
    """(..., E) length of every edge (E, 2) of meshes (..., V, 3) over its length in the rest mesh (V, 3)."""
    m, e = np.asarray(meshes, np.float64), np.asarray(edges)
    return np.linalg.norm(m[..., e[:, 0], :] - m[..., e[:, 1], :], axis=-1) / rest_lengths(rest_vertices, e)


def outside_share(ratios, lo: float = EDGE_RATIO_RANGE[0], hi: float = EDGE_RATIO_RANGE[1]) -> np.ndarray:
    """(...,) share of the edges whose ratio (..., E) lies outside [lo, hi]."""
    r = np.asarray(ratios)
    return ((r < lo) | (r > hi)).mean(axis=-1)


class EdgeLengthLoss:
    """Per-mesh mean over the template's edges of (length / rest length - 1)^2, times a weight.

    edges (E, 2) and rest lengths (E,) in the units of the meshes it scores (the targets' normalised units:
    metres over the stats' pos_scale). A collapsed edge costs 1, an edge at its rest length 0.
    """

    def __init__(self, edges, rest_lengths, weight: float):
        if weight < 0:
            raise ValueError(f"edge_weight = {weight}: must be >= 0")
        rest = np.asarray(rest_lengths, np.float64)
        if rest.ndim != 1 or len(rest) != len(edges) or not (rest > 0).all():
            raise ValueError("rest_lengths: one positive length per edge")
        self.edges = torch.as_tensor(np.asarray(edges, np.int64)).reshape(-1, 2)
        self.rest = torch.as_tensor(rest, dtype=torch.float32)
        self.weight = float(weight)

    @classmethod
    def of_template(cls, template, scale: float, weight: float) -> "EdgeLengthLoss":
        """For meshes in units of `scale` metres (a template's vertices are in metres)."""
        return cls(template.edges, rest_lengths(template.vertices, template.edges) / scale, weight)

    def __call__(self, meshes: torch.Tensor) -> torch.Tensor:
        """(B,) weighted penalty of meshes (B, V, 3)."""
        d = meshes[:, self.edges[:, 0]] - meshes[:, self.edges[:, 1]]
        ratio = d.square().sum(-1).clamp_min(1e-20).sqrt() / self.rest.to(meshes)
        return self.weight * (ratio - 1.0).square().mean(-1)
