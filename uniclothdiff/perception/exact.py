"""Small-vector arithmetic that gives the same bits on every host.

numpy hands `np.linalg.norm` of a vector (``sqrt(dot(x, x))``), ``@`` and ``np.linalg.svd`` to
OpenBLAS / LAPACK, whose kernel is chosen at run time from the CPU (SkylakeX, Haswell, Zen, ...):
the same inputs then round differently by an ulp or so from host to host, which changed the
fuse stage's camera poses and, through them, its point clouds. These helpers use only
element-wise ufuncs in a fixed order (IEEE-exact per operation, no FMA contraction, no
dispatch), so the perception pipeline is a function of its inputs alone.
"""
from __future__ import annotations

import numpy as np


def norm(v) -> np.ndarray:
    """Euclidean norm over the last axis (length 2, 3 or 4), summed left to right."""
    v = np.asarray(v)
    s = v[..., 0] * v[..., 0]
    for i in range(1, v.shape[-1]):
        s = s + v[..., i] * v[..., i]
    return np.sqrt(s)


def matmul(a, b) -> np.ndarray:
    """a @ b for a small inner dimension (..., n, k) @ (..., k, m), summed left to right, in a's and b's dtype."""
    a, b = np.asarray(a), np.asarray(b)
    out = a[..., :, 0:1] * b[..., 0:1, :]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j:j + 1] * b[..., j:j + 1, :]
    return out


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalised first (sim.colliders.quat_to_matrix's formula)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q / norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def perpendicular_basis(u) -> np.ndarray:
    """(2, 3) orthonormal rows spanning the plane perpendicular to the unit vector u."""
    u = np.asarray(u, dtype=np.float64)
    a = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])  # the axis least aligned with u keeps it stable
    a = a / norm(a)
    return np.stack([a, np.cross(u, a)])
