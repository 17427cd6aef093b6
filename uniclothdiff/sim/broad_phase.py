"""Broad phase of the self-collision queries (numba): which element boxes overlap.

- `element_boxes`: per-element boxes (faces or edges) from per-vertex bounds (a step's swept motion).
- `box_pairs`: boxes of set A against boxes of set B on a uniform grid (sorted cell keys).
- `unshared_pairs`: drop the candidate pairs whose elements share a vertex (a mesh's own adjacency).

The narrow phase (closest points, CCD) is in `uniclothdiff.sim.geometry`, the crossing test in
`uniclothdiff.sim.intersection`.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def element_boxes(lo, hi, cells):
    """Lower and upper corners (C,3) of the boxes spanning per-vertex bounds lo/hi over each cell's
    vertices (faces or edges)."""
    n, m = cells.shape
    cmin, cmax = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        for c in range(3):
            a, b = lo[cells[k, 0], c], hi[cells[k, 0], c]
            for j in range(1, m):
                a = min(a, lo[cells[k, j], c])
                b = max(b, hi[cells[k, j], c])
            cmin[k, c], cmax[k, c] = a, b
    return cmin, cmax


@njit(cache=True)
def box_pairs(amin, amax, bmin, bmax, same):
    """Index pairs (a, b) whose axis-aligned boxes overlap; with same=True A is B and only a < b.

    B's boxes are binned by their lower corner on a grid whose cell is the 99th percentile of
    their extents, so a query box scans the cells from its lower corner minus one cell to its
    upper corner; the few B boxes larger than a cell (fast-moving parts) are tested against
    every A box instead. Pairs come ordered by a, then by b's place in the grid (cell key, the
    large boxes last).
    """
    nb = bmin.shape[0]
    na = amin.shape[0]
    out = np.empty((max(16, 8 * (na + nb)), 2), dtype=np.int64)
    if nb == 0 or na == 0:
        return out[:0]
    ext = np.empty(nb)
    for b in range(nb):
        e = 0.0
        for c in range(3):
            e = max(e, bmax[b, c] - bmin[b, c])
        ext[b] = e
    size = max(np.sort(ext)[int(0.99 * (nb - 1))], 1e-9)
    big = ext > size
    lo = np.empty(3)
    for c in range(3):
        lo[c] = min(bmin[:, c].min(), amin[:, c].min()) - size
    dims = np.zeros(3, dtype=np.int64)
    cell = np.empty((nb, 3), dtype=np.int64)
    for b in range(nb):
        for c in range(3):
            cell[b, c] = np.int64((bmin[b, c] - lo[c]) / size)
            dims[c] = max(dims[c], cell[b, c] + 2)
    for a in range(na):
        for c in range(3):
            dims[c] = max(dims[c], np.int64((amax[a, c] - lo[c]) / size) + 2)
    keys = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    for b in range(nb):
        if big[b]:
            keys[b] = -1  # kept out of the grid: sorted first, never in a scanned range
    order = np.argsort(keys)
    skeys = keys[order]
    sbox = np.empty((nb, 6))  # B's boxes in key order (lower, upper corner): scans read them contiguously
    for k in range(nb):
        for c in range(3):
            sbox[k, c] = bmin[order[k], c]
            sbox[k, 3 + c] = bmax[order[k], c]
    n_big = 0
    while n_big < nb and skeys[n_big] < 0:
        n_big += 1
    n_cells = dims[0] * dims[1] * dims[2]
    dense = n_cells <= 16 * nb + 4096  # a table of where each cell starts, else binary search
    start = np.zeros(n_cells + 1 if dense else 1, dtype=np.int64)
    if dense:
        for k in range(n_big, nb):
            start[skeys[k] + 1] += 1
        start[0] = n_big
        for c in range(n_cells):
            start[c + 1] += start[c]
    d1, d2 = dims[1], dims[2]
    m = 0
    for a in range(na):
        q0, q1, q2, q3, q4, q5 = amin[a, 0], amin[a, 1], amin[a, 2], amax[a, 0], amax[a, 1], amax[a, 2]
        x0, x1 = max(np.int64((q0 - lo[0]) / size) - 1, 0), np.int64((q3 - lo[0]) / size)
        y0, y1 = max(np.int64((q1 - lo[1]) / size) - 1, 0), np.int64((q4 - lo[1]) / size)
        z0, z1 = max(np.int64((q2 - lo[2]) / size) - 1, 0), np.int64((q5 - lo[2]) / size)
        first_b = a + 1 if same else 0
        ny = y1 - y0 + 1
        n_col = (x1 - x0 + 1) * ny
        for col in range(n_col + 1):  # the grid's columns (x, y) over the box, then the large boxes
            if col < n_col:
                row = ((x0 + col // ny) * d1 + y0 + col % ny) * d2
                if dense:
                    k0, k1 = start[row + z0], start[row + z1 + 1]
                else:
                    k0, k1 = np.searchsorted(skeys, row + z0), np.searchsorted(skeys, row + z1 + 1)
            else:
                k0, k1 = 0, n_big
            out = _reserved(out, m, k1 - k0)
            for k in range(k0, k1):  # branch-free: every k writes a row, only a hit keeps it
                b = order[k]
                hit = (b >= first_b) & (q0 <= sbox[k, 3]) & (q3 >= sbox[k, 0]) & (q1 <= sbox[k, 4]) \
                    & (q4 >= sbox[k, 1]) & (q2 <= sbox[k, 5]) & (q5 >= sbox[k, 2])
                out[m, 0] = a
                out[m, 1] = b
                m += hit
    return out[:m].copy()


@njit(cache=True)
def _reserved(out, m, extra):
    """out, or a copy of its first m rows with room for at least m + extra."""
    if m + extra <= out.shape[0]:
        return out
    grown = np.empty((2 * (m + extra), 2), dtype=np.int64)
    grown[:m] = out[:m]
    return grown


@njit(cache=True)
def unshared_pairs(pairs, a_cells, b_cells):
    """The pairs (a, b) whose cells (rows of vertex ids: a vertex as a 1-column row, an edge, a face)
    share no vertex, in their order."""
    keep = np.empty(pairs.shape[0], dtype=np.bool_)
    for k in range(pairs.shape[0]):
        ok = True
        for i in range(a_cells.shape[1]):
            for j in range(b_cells.shape[1]):
                if a_cells[pairs[k, 0], i] == b_cells[pairs[k, 1], j]:
                    ok = False
        keep[k] = ok
    return pairs[keep]
