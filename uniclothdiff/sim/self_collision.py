"""Vertex-vertex self-collision: spheres of the collision radius, found on a hash grid.

Pairs closer than the collision radius are pushed apart along the direction they had
at the start of the step, so two layers that were apart cannot cross in one step.
Pairs that are near each other on the cloth itself (geodesic distance below the
exclusion distance) are neighbours, not collisions, and are skipped.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from . import kernels


class SelfCollision:
    """Broad phase and exclusion list for one mesh."""

    def __init__(self, rest_vertices, edges, radius_m: float, exclusion_m: float):
        n = len(rest_vertices)
        self.n_vertices = n
        self.radius = radius_m
        length = np.linalg.norm(rest_vertices[edges[:, 0]] - rest_vertices[edges[:, 1]], axis=1)
        graph = sp.coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
        near = sp.csr_matrix(np.isfinite(dijkstra(graph, directed=False, limit=exclusion_m)))
        near.sort_indices()
        self.excl_ptr = near.indptr.astype(np.int64)
        self.excl_idx = near.indices.astype(np.int64)

    def is_excluded(self, i: int, j: int) -> bool:
        """Whether vertices i and j are cloth neighbours rather than collision candidates."""
        return bool(kernels._is_excluded(self.excl_ptr, self.excl_idx, i, j))

    def close_pairs(self, x: np.ndarray, distance_m: float) -> np.ndarray:
        """Non-neighbour vertex pairs (i < j) closer than distance_m."""
        return kernels.close_pairs(np.ascontiguousarray(x, dtype=np.float64), distance_m,
                                   self.excl_ptr, self.excl_idx)

    def detect(self, x0: np.ndarray, slack_m: float) -> "PairContacts | None":
        """Pairs that may come closer than the radius during this step."""
        pairs = self.close_pairs(x0, self.radius + slack_m)
        if len(pairs) == 0:
            return None
        d = x0[pairs[:, 0]] - x0[pairs[:, 1]]
        norm = np.linalg.norm(d, axis=1)
        ok = norm > 1e-9
        if not ok.all():
            pairs, d, norm = pairs[ok], d[ok], norm[ok]
        if len(pairs) == 0:
            return None
        return PairContacts(pairs, d / norm[:, None], self.radius, self.n_vertices)


class PairContacts:
    """Separation forces for the pairs found at the start of one step."""

    def __init__(self, pairs, normals, radius_m, n_vertices):
        self.i = np.ascontiguousarray(pairs[:, 0])
        self.j = np.ascontiguousarray(pairs[:, 1])
        self.n = np.ascontiguousarray(normals)
        self.radius = radius_m
        count = np.bincount(np.r_[self.i, self.j], minlength=n_vertices)
        # Constraint averaging: a vertex in many pairs shares its correction among them.
        self.relax = 1.0 / np.maximum(count[self.i], count[self.j])
        self.lam = np.zeros(len(self.i))

    def update(self, x, stiffness, force):
        """One projected Jacobi update of the pair forces, added to force (V,3)."""
        kernels.pair_update(x, self.i, self.j, self.n, self.relax, stiffness, self.radius, self.lam, force)

    def project(self, x, inv_mass, sweeps: int = 4) -> float:
        """Separate pairs still closer than the radius by moving positions (in place)."""
        return kernels.pair_project(x, self.i, self.j, self.n, self.relax, inv_mass, self.radius, sweeps)
