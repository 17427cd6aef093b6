"""Self-intersection of a cloth mesh: edges that pass through a triangle they share no vertex with.

This is the invariant the simulator guarantees and the simulate stage checks on every
saved state (`uniclothdiff.sim.episodes.rejection_reason`); tests and benchmarks use it too.
"""
from __future__ import annotations

import numpy as np

from . import broad_phase, geometry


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
    return int(geometry.crossing_count(x, faces, edges, pairs))


def crossings_per_frame(frames, faces, edges) -> np.ndarray:
    """Crossing count of every state in frames (T,V,3)."""
    return np.array([crossings(f, faces, edges) for f in np.asarray(frames)], dtype=np.int64)
