"""Geodesic patch partition of a mesh: farthest point sampling plus geodesic Voronoi cells."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra


def edge_graph(vertices: np.ndarray, edges: np.ndarray) -> sp.csr_matrix:
    """Return the symmetric edge-length weighted adjacency matrix of the mesh."""
    v = np.asarray(vertices, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    n = v.shape[0]
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    # csgraph treats stored zeros as missing edges, so coincident vertices keep a tiny weight.
    w = np.maximum(w, 1e-12)
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]),
                                              np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n))
    return g.tocsr()


def patch_partition(vertices: np.ndarray, edges: np.ndarray, n_patches: int,
                    seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Split the mesh into n_patches geodesic Voronoi cells around farthest-point centres.

    Returns (centres (P,) int64 vertex indices, assignment (V,) int64 in [0, P)).
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = v.shape[0]
    p = int(n_patches)
    if p < 1:
        raise ValueError(f"patch_partition: n_patches must be >= 1, got {n_patches}")
    if p > n:
        raise ValueError(f"patch_partition: n_patches={p} exceeds the {n} vertices of the mesh")
    g = edge_graph(v, edges)

    rng = np.random.default_rng(seed)
    centres = np.empty(p, dtype=np.int64)
    centres[0] = int(rng.integers(n))
    mind = dijkstra(g, directed=False, indices=int(centres[0]))
    for k in range(1, p):
        # Unreachable vertices sit at +inf, so every other component is seeded before any refinement.
        cand = mind.copy()
        cand[centres[:k]] = -1.0
        nxt = int(np.argmax(cand))
        centres[k] = nxt
        if np.isinf(mind[nxt]):
            mind = np.minimum(mind, dijkstra(g, directed=False, indices=nxt))
        else:
            # Only vertices closer to the new centre than the current radius can change.
            d = dijkstra(g, directed=False, indices=nxt, limit=float(mind[nxt]))
            mind = np.minimum(mind, d)

    _, _, sources = dijkstra(g, directed=False, indices=centres, min_only=True,
                             return_predecessors=True)
    slot = np.full(n, -1, dtype=np.int64)
    slot[centres] = np.arange(p)
    assignment = np.where(sources >= 0, slot[np.clip(sources, 0, None)], -1)

    lost = np.nonzero(assignment < 0)[0]
    if lost.size:
        # More components than patches: fall back to the nearest centre in space.
        d2 = ((v[lost, None, :] - v[None, centres, :]) ** 2).sum(-1)
        assignment[lost] = np.argmin(d2, axis=1)
    # Ties between coincident centres must not leave a cell empty.
    assignment[centres] = np.arange(p)
    return centres, assignment.astype(np.int64)
