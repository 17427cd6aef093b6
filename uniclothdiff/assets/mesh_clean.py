"""Cleaning a raw triangle mesh: weld duplicate vertices, drop bad faces and unused vertices, keep one piece."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


def merge_vertices(v: np.ndarray, f: np.ndarray, tol: float):
    """Weld vertices closer than tol (by grid snapping) and remap faces."""
    # Snapping relative to the bbox corner keeps the integer keys small for meshes far from 0.
    key = np.round((v - v.min(axis=0)) / tol).astype(np.int64) if tol > 0 else v
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    # Keep the first occurrence's exact coordinates and the file's vertex order.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return v[first[order]], rank[inverse.reshape(-1)][f]


def clean_faces(v: np.ndarray, f: np.ndarray):
    """Drop faces with repeated corners, zero area or a duplicate vertex set."""
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300) if len(v) else 1.0
    flat = area2 <= 1e-14 * scale * scale
    keep = ~(repeated | flat)
    n_degenerate = int((~keep).sum())
    f = f[keep]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    n_duplicate = f.shape[0] - first.size
    return f[np.sort(first)], n_degenerate, n_duplicate


def compact(v: np.ndarray, f: np.ndarray):
    """Remove vertices no face references and renumber the faces."""
    used = np.zeros(v.shape[0], dtype=bool)
    used[f.ravel()] = True
    remap = -np.ones(v.shape[0], dtype=np.int64)
    remap[used] = np.arange(int(used.sum()))
    return v[used], remap[f], int((~used).sum())


def largest_component(v: np.ndarray, f: np.ndarray):
    """Keep the connected component with the most vertices; return what was dropped."""
    n = v.shape[0]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    n_comp, label = connected_components(g, directed=False)
    if n_comp <= 1:
        return v, f, 0, 0, 0
    sizes = np.bincount(label, minlength=n_comp)
    # Ties go to the lowest label, i.e. the component that appears first in the file.
    best = int(np.argmax(sizes))
    keep_face = label[f[:, 0]] == best
    v2, f2, dropped_v = compact(v, f[keep_face])
    return v2, f2, n_comp - 1, dropped_v, int((~keep_face).sum())
