"""Strain projection of mesh estimates: each triangle's stretches clamped both ways to the simulator's limit.

A DPM estimate can put vertices near the garment's surface in clumps (edges collapsed to a fraction of their
rest length, docs/decisions.md#dpm-shape); no state the simulator produces looks like that. The projection is
the simulator's own strain limiting (sim/kernels.limit_strain: a triangle's deformation gradient reshaped to
its clamped principal stretches, Gauss-Seidel over the triangles) applied to a finished estimate, with two
differences: stretches are clamped to [1 - max_stretch, 1 + max_stretch] (a cloth takes compression by
bending, not in its plane) and every vertex weighs the same (an estimate has no pinned vertex). It stops once
every triangle is within the limit. The evaluate stage reports each projected method as a row of its own
(evaluate.projection_sweeps), next to the raw estimate.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..sim.kernels import _deformation, _polar_2
from ..sim.mesh_operators import triangle_frames


@njit(cache=True)
def _project(x, faces, G, Dm, lo, hi, sweeps):
    """Clamp every triangle's principal stretches into [lo, hi] (in place); returns the sweeps run."""
    F = np.empty((3, 2))
    U = np.empty((3, 2))
    S = np.empty(2)
    V = np.empty((2, 2))
    q = np.empty((3, 3))
    for sweep in range(sweeps):
        moved = False
        for t in range(faces.shape[0]):
            _deformation(x, faces, G, t, F)
            _polar_2(F, U, S, V)
            if S[0] <= hi and S[1] >= lo:
                continue
            moved = True
            s0, s1 = min(max(S[0], lo), hi), min(max(S[1], lo), hi)
            # Target corners F' Dm, F' = U diag(s) V^T, corner 0 at the origin; then the triangle's centroid kept.
            for c in range(3):
                a0 = U[c, 0] * s0 * V[0, 0] + U[c, 1] * s1 * V[0, 1]
                a1 = U[c, 0] * s0 * V[1, 0] + U[c, 1] * s1 * V[1, 1]
                q[0, c] = 0.0
                q[1, c] = a0 * Dm[t, 0, 0] + a1 * Dm[t, 1, 0]
                q[2, c] = a0 * Dm[t, 0, 1] + a1 * Dm[t, 1, 1]
            for c in range(3):
                shift = (x[faces[t, 0], c] + x[faces[t, 1], c] + x[faces[t, 2], c]
                         - q[0, c] - q[1, c] - q[2, c]) / 3.0
                for k in range(3):
                    x[faces[t, k], c] = q[k, c] + shift
        if not moved:
            return sweep
    return sweeps


class StrainProjection:
    """Projects meshes (..., V, 3) of one template onto triangle stretches within 1 -/+ max_stretch."""

    def __init__(self, template, max_stretch: float, sweeps: int):
        if not 0.0 < max_stretch < 1.0:
            raise ValueError(f"max_stretch = {max_stretch}: must be in (0, 1)")
        if sweeps < 1:
            raise ValueError(f"sweeps = {sweeps}: must be >= 1")
        self.faces = np.ascontiguousarray(template.faces, dtype=np.int64)
        self.Dm, self.G = triangle_frames(np.asarray(template.vertices, np.float64), self.faces)
        self.lo, self.hi, self.sweeps = 1.0 - max_stretch, 1.0 + max_stretch, int(sweeps)

    def __call__(self, meshes: np.ndarray) -> np.ndarray:
        """The projected copy of meshes, in their dtype (computed in float64, one mesh at a time)."""
        m = np.asarray(meshes)
        flat = m.reshape(-1, *m.shape[-2:])
        out = np.empty_like(flat)
        for k, mesh in enumerate(flat):
            x = np.array(mesh, dtype=np.float64, order="C")
            _project(x, self.faces, self.G, self.Dm, self.lo, self.hi, self.sweeps)
            out[k] = x
        return out.reshape(m.shape)
