"""Self-intersection of a cloth mesh: edges that pass through a triangle they share no vertex with.

This is the invariant the simulator guarantees and the simulate stage checks on every
saved state (`uniclothdiff.sim.episodes.rejection_reason`); tests and benchmarks use it too.
`segment_crosses_triangle` is the exact-sign test of an edge passing through a triangle (the signs of
tetrahedron volumes, no tolerance); the candidate pairs come from the broad phase's boxes.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from . import broad_phase


# A copy of geometry._row, not an import: numba's cache (cache=True) is not invalidated when a kernel
# defined in another file changes, so every kernel here calls only kernels of this file.
@njit(cache=True, inline="always")
def _row(x, i):
    """Row i of x (N,3) as a tuple: a row view would cost a reference count, in the hottest loops."""
    return x[i, 0], x[i, 1], x[i, 2]


@njit(cache=True, inline="always")
def _orient(a, b, c, d):
    """Sign of the volume of tetrahedron abcd (positive, negative or zero)."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    wx, wy, wz = d[0] - a[0], d[1] - a[1], d[2] - a[2]
    det = ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)
    return det


@njit(cache=True, inline="always")
def segment_crosses_triangle(p, q, a, b, c):
    """Whether segment pq passes through the interior of triangle abc (touching does not count)."""
    s1 = _orient(a, b, c, p)
    s2 = _orient(a, b, c, q)
    if s1 * s2 >= 0.0:
        return False
    o1 = _orient(p, q, a, b)
    o2 = _orient(p, q, b, c)
    o3 = _orient(p, q, c, a)
    return (o1 > 0.0 and o2 > 0.0 and o3 > 0.0) or (o1 < 0.0 and o2 < 0.0 and o3 < 0.0)


@njit(cache=True)
def crossing_count(x, faces, edges, pairs):
    """How many candidate (edge, face) pairs sharing no vertex cross each other."""
    count = 0
    for k in range(pairs.shape[0]):
        e, f = pairs[k, 0], pairs[k, 1]
        i, j = edges[e, 0], edges[e, 1]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if i == a or i == b or i == c or j == a or j == b or j == c:
            continue
        if segment_crosses_triangle(_row(x, i), _row(x, j), _row(x, a), _row(x, b), _row(x, c)):
            count += 1
    return count


def _boxes(x, cells):
    p = x[cells]
    return np.ascontiguousarray(p.min(axis=1)), np.ascontiguousarray(p.max(axis=1))


def crossings(positions, faces, edges) -> int:
    """Number of (edge, triangle) pairs that share no vertex and cross, at one state (V,3)."""
    x = np.ascontiguousarray(positions, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    edges = np.ascontiguousarray(edges, dtype=np.int64)
    emin, emax = _boxes(x, edges)
    fmin, fmax = _boxes(x, faces)
    pairs = broad_phase.box_pairs(emin, emax, fmin, fmax, False)
    return int(crossing_count(x, faces, edges, pairs))


def crossings_per_frame(frames, faces, edges) -> np.ndarray:
    """Crossing count of every state in frames (T,V,3)."""
    return np.array([crossings(f, faces, edges) for f in np.asarray(frames)], dtype=np.int64)
