"""Compiled inner loops of the cloth step (numba): local projections, contact updates, broad phase.

These run several times per time step over every edge, contact and pair; written as
plain loops they avoid the per-call overhead that dominates numpy at cloth sizes.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def stretch_rhs(x, e0, e1, rest_length, weight, base, out):
    """out = base + sum_e w_e S_e^T p_e with p_e the edge projected to its rest length."""
    out[:] = base
    for e in range(e0.shape[0]):
        i, j = e0[e], e1[e]
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        dz = x[i, 2] - x[j, 2]
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        s = weight[e] * rest_length[e] / max(length, 1e-12)
        out[i, 0] += s * dx
        out[i, 1] += s * dy
        out[i, 2] += s * dz
        out[j, 0] -= s * dx
        out[j, 1] -= s * dy
        out[j, 2] -= s * dz


@njit(cache=True)
def contact_update(x, x0, idx, normal, surface, slide, stiffness, friction, lam, tangential, force):
    """Projected Jacobi update of normal (Signorini) and Coulomb friction forces; adds them to force."""
    for k in range(idx.shape[0]):
        i = idx[k]
        d = stiffness[i]
        nx, ny, nz = normal[k, 0], normal[k, 1], normal[k, 2]
        gap = (x[i, 0] - surface[k, 0]) * nx + (x[i, 1] - surface[k, 1]) * ny + (x[i, 2] - surface[k, 2]) * nz
        lk = max(0.0, lam[k] - d * gap)
        lam[k] = lk
        # Slip: motion relative to the surface; only its tangential part meets friction.
        sx = x[i, 0] - x0[i, 0] - slide[k, 0]
        sy = x[i, 1] - x0[i, 1] - slide[k, 1]
        sz = x[i, 2] - x0[i, 2] - slide[k, 2]
        sn = sx * nx + sy * ny + sz * nz
        tx = tangential[k, 0] - d * (sx - sn * nx)
        ty = tangential[k, 1] - d * (sy - sn * ny)
        tz = tangential[k, 2] - d * (sz - sn * nz)
        tn = np.sqrt(tx * tx + ty * ty + tz * tz)
        limit = friction * lk
        scale = 1.0 if tn <= limit else limit / max(tn, 1e-12)
        if lk <= 0.0:
            scale = 0.0
        tangential[k, 0] = tx * scale
        tangential[k, 1] = ty * scale
        tangential[k, 2] = tz * scale
        force[i, 0] += lk * nx + tx * scale
        force[i, 1] += lk * ny + ty * scale
        force[i, 2] += lk * nz + tz * scale


@njit(cache=True)
def pair_update(x, pi, pj, normal, relax, stiffness, radius, lam, force):
    """Projected Jacobi update of self-collision pair forces; adds them to force."""
    for k in range(pi.shape[0]):
        i, j = pi[k], pj[k]
        gap = -radius
        for c in range(3):
            gap += (x[i, c] - x[j, c]) * normal[k, c]
        compliance = 1.0 / stiffness[i] + 1.0 / stiffness[j]
        lk = max(0.0, lam[k] - relax[k] * gap / compliance)
        lam[k] = lk
        for c in range(3):
            force[i, c] += lk * normal[k, c]
            force[j, c] -= lk * normal[k, c]


@njit(cache=True)
def pair_project(x, pi, pj, normal, relax, inv_mass, radius, sweeps):
    """Separate pairs still closer than the radius by moving positions; returns the worst gap left."""
    n = x.shape[0]
    delta = np.zeros((n, 3))
    worst = 0.0
    for _ in range(sweeps):
        worst = 0.0
        delta[:] = 0.0
        for k in range(pi.shape[0]):
            i, j = pi[k], pj[k]
            gap = -radius
            for c in range(3):
                gap += (x[i, c] - x[j, c]) * normal[k, c]
            if gap < 0.0:
                worst = min(worst, gap)
                wi = inv_mass[i] / (inv_mass[i] + inv_mass[j])
                for c in range(3):
                    delta[i, c] -= relax[k] * gap * wi * normal[k, c]
                    delta[j, c] += relax[k] * gap * (1.0 - wi) * normal[k, c]
        if worst >= 0.0:
            break
        for i in range(n):
            for c in range(3):
                x[i, c] += delta[i, c]
    return worst


@njit(cache=True)
def _is_excluded(excl_ptr, excl_idx, i, j):
    lo, hi = excl_ptr[i], excl_ptr[i + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        v = excl_idx[mid]
        if v == j:
            return True
        if v < j:
            lo = mid + 1
        else:
            hi = mid
    return False


@njit(cache=True)
def close_pairs(x, cutoff, excl_ptr, excl_idx):
    """Pairs (i < j) closer than cutoff that are not in the sorted per-vertex exclusion lists.

    Broad phase on a uniform grid of cell size = cutoff: cells get collision-free linear ids
    over the bounding box and the vertices are reordered by cell, so each vertex scans the
    three columns of cells around it in contiguous memory; a dense table gives where each
    cell starts (a binary search replaces it when the box is mostly empty).
    """
    n = x.shape[0]
    lo = np.empty(3)
    for c in range(3):
        lo[c] = x[:, c].min()
    cell = np.empty((n, 3), dtype=np.int64)
    dims = np.zeros(3, dtype=np.int64)
    for i in range(n):
        for c in range(3):
            cell[i, c] = np.int64((x[i, c] - lo[c]) / cutoff)
            dims[c] = max(dims[c], cell[i, c] + 2)
    keys = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(keys)
    sorted_keys = keys[order]
    xs = np.empty((n, 3))
    for a in range(n):
        for c in range(3):
            xs[a, c] = x[order[a], c]
    n_cells = dims[0] * dims[1] * dims[2]
    dense = n_cells <= 16 * n + 4096
    start = np.zeros(n_cells + 1 if dense else 1, dtype=np.int64)
    if dense:
        for k in range(n):
            start[sorted_keys[k] + 1] += 1
        for c in range(n_cells):
            start[c + 1] += start[c]
    cap = 4 * n + 16
    out = np.empty((cap, 2), dtype=np.int64)
    m = 0
    c2 = cutoff * cutoff
    for a in range(n):
        i = order[a]
        ci = cell[i]
        for dx in range(-1, 2):
            cx = ci[0] + dx
            if cx < 0:
                continue
            for dy in range(-1, 2):
                cy = ci[1] + dy
                if cy < 0:
                    continue
                # The cells (cx, cy, cz-1..cz+1) have consecutive ids: one lookup, one scan.
                first = (cx * dims[1] + cy) * dims[2] + max(ci[2] - 1, 0)
                last = (cx * dims[1] + cy) * dims[2] + ci[2] + 1
                if dense:
                    b = start[first]
                else:
                    lo_, hi_ = 0, n
                    while lo_ < hi_:
                        mid = (lo_ + hi_) // 2
                        if sorted_keys[mid] < first:
                            lo_ = mid + 1
                        else:
                            hi_ = mid
                    b = lo_
                if b <= a:  # each pair once: only partners later in cell order
                    b = a + 1
                while b < n and sorted_keys[b] <= last:
                    d0 = xs[a, 0] - xs[b, 0]
                    d1 = xs[a, 1] - xs[b, 1]
                    d2 = xs[a, 2] - xs[b, 2]
                    if d0 * d0 + d1 * d1 + d2 * d2 < c2:
                        j = order[b]
                        lo_i, hi_j = min(i, j), max(i, j)
                        if not _is_excluded(excl_ptr, excl_idx, lo_i, hi_j):
                            if m == cap:
                                grown = np.empty((2 * cap, 2), dtype=np.int64)
                                grown[:cap] = out
                                out = grown
                                cap *= 2
                            out[m, 0] = lo_i
                            out[m, 1] = hi_j
                            m += 1
                    b += 1
    return out[:m].copy()


@njit(cache=True)
def box_signed_distance(x, position, rotation, half):
    """Signed distance, outward normal and closest surface point of an oriented box for each row of x."""
    n = x.shape[0]
    phi = np.empty(n)
    normal = np.empty((n, 3))
    closest = np.empty((n, 3))
    loc = np.empty(3)
    q = np.empty(3)
    nl = np.empty(3)
    cl = np.empty(3)
    for i in range(n):
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += (x[i, k] - position[k]) * rotation[k, c]
            loc[c] = s
            q[c] = abs(s) - half[c]
        out2 = 0.0
        for c in range(3):
            if q[c] > 0.0:
                out2 += q[c] * q[c]
        if out2 > 0.0:
            outside = np.sqrt(out2)
            phi[i] = outside
            for c in range(3):
                cl[c] = min(max(loc[c], -half[c]), half[c])
                nl[c] = (loc[c] - cl[c]) / outside
        else:
            axis = 0
            for c in range(1, 3):
                if q[c] > q[axis]:
                    axis = c
            phi[i] = q[axis]
            sign = 1.0 if loc[axis] >= 0.0 else -1.0
            for c in range(3):
                cl[c] = loc[c]
                nl[c] = 0.0
            nl[axis] = sign
            cl[axis] = sign * half[axis]
        for c in range(3):
            sn = 0.0
            sc = position[c]
            for k in range(3):
                sn += rotation[c, k] * nl[k]
                sc += rotation[c, k] * cl[k]
            normal[i, c] = sn
            closest[i, c] = sc
    return phi, normal, closest
