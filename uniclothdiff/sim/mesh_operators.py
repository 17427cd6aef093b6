"""The rest mesh's discrete operators of the cloth solver: triangle areas, the cotangent Laplacian (bending),
boundary vertices and each triangle's rest frame (strain)."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle (m^2)."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray, vertex_area: np.ndarray) -> sp.csr_matrix:
    """Area-normalised cotangent Laplacian: (L x)_i is the mean-curvature normal (1/m)."""
    n = len(vertices)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3], faces[:, k]
        u = vertices[i] - vertices[o]
        v = vertices[j] - vertices[o]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(cross, 1e-12)
        cot = np.clip(cot, -1e3, 1e3)
        rows += [i, j]
        cols += [j, i]
        vals += [0.5 * cot, 0.5 * cot]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    offdiag = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    lap = offdiag - sp.diags(np.asarray(offdiag.sum(axis=1)).ravel())
    return (sp.diags(1.0 / np.maximum(vertex_area, 1e-12)) @ lap).tocsr()


def boundary_vertices(faces: np.ndarray) -> np.ndarray:
    """Indices of vertices on boundary edges (edges used by exactly one triangle)."""
    e = np.sort(np.r_[faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return np.unique(uniq[count == 1])


def triangle_frames(vertices: np.ndarray, faces: np.ndarray):
    """Per triangle: the rest edge matrix Dm (2x2, in the triangle's own plane) and G = [[-1,-1],[1,0],[0,1]] Dm^-1.

    With X the 3x3 matrix of corner positions (one per row), X^T G is the deformation gradient (3x2).
    """
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    e1, e2 = b - a, c - a
    t1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    nrm = np.cross(e1, e2)
    t2 = np.cross(nrm / np.linalg.norm(nrm, axis=1, keepdims=True), t1)
    dm = np.stack([np.stack([np.einsum("ij,ij->i", e1, t1), np.einsum("ij,ij->i", e2, t1)], 1),
                   np.stack([np.einsum("ij,ij->i", e1, t2), np.einsum("ij,ij->i", e2, t2)], 1)], 1)
    corner = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    g = corner[None] @ np.linalg.inv(dm)
    return np.ascontiguousarray(dm), np.ascontiguousarray(g)
