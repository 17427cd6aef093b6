"""Broad phase of the self-collision queries (numba): which element boxes overlap.

- `element_boxes`: per-element boxes (faces or edges) from per-vertex bounds (a step's swept motion).
- `box_pairs`: boxes of set A against boxes of set B on a uniform grid (sorted cell keys).
- `unshared_pairs`: drop the candidate pairs whose elements share a vertex (a mesh's own adjacency).

The narrow phase (closest points, CCD, crossing test) is in `uniclothdiff.sim.geometry`.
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
    every A box instead.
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
    sbmin = np.empty((nb, 3))  # B's boxes in key order: the scan below reads them contiguously
    sbmax = np.empty((nb, 3))
    for k in range(nb):
        for c in range(3):
            sbmin[k, c] = bmin[order[k], c]
            sbmax[k, c] = bmax[order[k], c]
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
    m = 0
    c0 = np.empty(3, dtype=np.int64)
    c1 = np.empty(3, dtype=np.int64)
    for a in range(na):
        a0, a1, a2 = amin[a, 0], amin[a, 1], amin[a, 2]
        a3, a4, a5 = amax[a, 0], amax[a, 1], amax[a, 2]
        for c in range(3):
            c0[c] = max(np.int64((amin[a, c] - lo[c]) / size) - 1, 0)
            c1[c] = np.int64((amax[a, c] - lo[c]) / size)
        for cx in range(c0[0], c1[0] + 1):
            for cy in range(c0[1], c1[1] + 1):
                first = (cx * dims[1] + cy) * dims[2] + c0[2]
                last = (cx * dims[1] + cy) * dims[2] + c1[2]
                if dense:
                    k = start[first]
                else:
                    lo_, hi_ = n_big, nb
                    while lo_ < hi_:
                        mid = (lo_ + hi_) // 2
                        if skeys[mid] < first:
                            lo_ = mid + 1
                        else:
                            hi_ = mid
                    k = lo_
                while k < nb and skeys[k] <= last:
                    b = order[k]
                    j = k
                    k += 1
                    if (same and b <= a) or a0 > sbmax[j, 0] or a3 < sbmin[j, 0] \
                            or a1 > sbmax[j, 1] or a4 < sbmin[j, 1] \
                            or a2 > sbmax[j, 2] or a5 < sbmin[j, 2]:
                        continue
                    if m == out.shape[0]:
                        out = _grown(out)
                    out[m, 0] = a
                    out[m, 1] = b
                    m += 1
        for k in range(n_big):
            b = order[k]
            if (same and b <= a) or amin[a, 0] > bmax[b, 0] or amax[a, 0] < bmin[b, 0] \
                    or amin[a, 1] > bmax[b, 1] or amax[a, 1] < bmin[b, 1] \
                    or amin[a, 2] > bmax[b, 2] or amax[a, 2] < bmin[b, 2]:
                continue
            if m == out.shape[0]:
                out = _grown(out)
            out[m, 0] = a
            out[m, 1] = b
            m += 1
    return out[:m].copy()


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


@njit(cache=True)
def _grown(out):
    grown = np.empty((2 * out.shape[0], 2), dtype=np.int64)
    grown[:out.shape[0]] = out
    return grown
