"""Measures and checks of a triangle mesh: boundary edges and loops, face normals, smallest angles,
and whether it is one clean manifold sheet."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .mesh_clean import largest_component


def boundary_edges(f: np.ndarray) -> np.ndarray:
    """Undirected edges (sorted pairs) used by exactly one face."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    u, counts = np.unique(e, axis=0, return_counts=True)
    return u[counts == 1].reshape(-1, 2)


def loop_labels(n: int, be: np.ndarray) -> np.ndarray:
    """Label each vertex by the boundary loop it lies on (-1 for interior vertices)."""
    label = -np.ones(n, dtype=np.int64)
    if be.size:
        g = sp.coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
        _, comp = connected_components(g, directed=False)
        on = np.unique(be)
        _, label[on] = np.unique(comp[on], return_inverse=True)
    return label


def face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unnormalised face normals (twice the area vector)."""
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def min_angles(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Smallest interior angle of each triangle, in degrees."""
    p = v[f].astype(np.float64)
    out = []
    for i in range(3):
        d1, d2 = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
        c = (d1 * d2).sum(axis=1) / np.maximum(np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1), 1e-300)
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.min(out, axis=0)


def mesh_problem(v: np.ndarray, f: np.ndarray, n_loops: int) -> str | None:
    """Why (v, f) is not a clean cloth sheet with n_loops boundary loops, or None if it is."""
    import open3d as o3d

    if len(f) == 0:
        return "no faces"
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v.astype(np.float64)),
                                  o3d.utility.Vector3iVector(f.astype(np.int32)))
    if not m.is_edge_manifold(allow_boundary_edges=True):
        return "an edge with more than two faces"
    if not m.is_vertex_manifold():
        return "a non-manifold vertex"
    loops = int(loop_labels(len(v), boundary_edges(f)).max()) + 1
    if loops != n_loops:
        return f"{loops} boundary loops instead of {n_loops}"
    if largest_component(v, f)[2]:
        return "more than one connected component"
    return None
