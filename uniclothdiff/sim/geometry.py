"""Mesh-mesh geometry kernels (numba): closest points, pair stencils and CCD (broad phase: `broad_phase`;
the crossing test: `intersection`).

Every query works on the cloth's own primitives: vertices, edges and triangles. A
vertex-triangle (VT) or edge-edge (EE) pair is written as a 4-vertex stencil with
weights w (summing to zero), so that r = sum_k w_k x_k is the vector from the closest
point of one primitive to that of the other; forces, friction and CCD then use one code
path for both kinds.

- `point_triangle_weights` / `segment_segment_params`: closest points (Ericson, Real-Time
  Collision Detection 5.1); `pair_stencils`: the stencils of a broad phase's VT and EE pairs.
- `accd`: additive continuous collision detection (Li, Kaufman, Jiang 2021, "Codimensional
  IPC", section 5): a conservative time of impact under linear motion, with no root solve.

The small helpers are inlined into the per-pair loops (`inline="always"`) and read mesh
positions as tuples: a call with array arguments, or a row view, costs more than the
arithmetic it does there.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def point_triangle_weights(p, a, b, c):
    """Barycentric weights (u, v, w) of the point of triangle abc closest to p (scalar arithmetic:
    no temporary arrays in the hot loops of the pair queries)."""
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    bp0, bp1, bp2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return 1.0 - v, v, 0.0
    cp0, cp1, cp2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return 1.0 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1.0 - w, w
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return 1.0 - v - w, v, w


@njit(cache=True, inline="always")
def segment_segment_params(p1, q1, p2, q2):
    """Parameters (s, t) of the closest points p1 + s (q1 - p1) and p2 + t (q2 - p2)."""
    d10, d11, d12 = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d20, d21, d22 = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    r0, r1, r2 = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d10 * d10 + d11 * d11 + d12 * d12
    e = d20 * d20 + d21 * d21 + d22 * d22
    f = d20 * r0 + d21 * r1 + d22 * r2
    eps = 1e-20
    if a <= eps and e <= eps:
        return 0.0, 0.0
    if a <= eps:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = d10 * r0 + d11 * r1 + d12 * r2
    if e <= eps:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = d10 * d20 + d11 * d21 + d12 * d22
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-14 * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / a, 0.0), 1.0)
    return s, t


@njit(cache=True, inline="always")
def _row(x, i):
    """Row i of x (N,3) as a tuple: a row view would cost a reference count, in the hottest loops."""
    return x[i, 0], x[i, 1], x[i, 2]


@njit(cache=True, inline="always")
def stencil_weights(x, idx, is_vt, w):
    """Fill w (4,) with the closest-point weights of the stencil idx (4,) at positions x."""
    p0, p1, p2, p3 = _row(x, idx[0]), _row(x, idx[1]), _row(x, idx[2]), _row(x, idx[3])
    if is_vt:
        u, v, t = point_triangle_weights(p0, p1, p2, p3)
        w[0], w[1], w[2], w[3] = 1.0, -u, -v, -t
    else:
        s, t = segment_segment_params(p0, p1, p2, p3)
        w[0], w[1], w[2], w[3] = 1.0 - s, s, t - 1.0, -t


@njit(cache=True, inline="always")
def _stencil_distance(x, idx, is_vt, w):
    stencil_weights(x, idx, is_vt, w)
    r0 = r1 = r2 = 0.0
    for k in range(4):
        r0 += w[k] * x[idx[k], 0]
        r1 += w[k] * x[idx[k], 1]
        r2 += w[k] * x[idx[k], 2]
    return np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)


@njit(cache=True, inline="always")
def _adjacent(ring_ptr, ring_idx, i, j):
    """Whether j is in i's sorted one-ring (CSR rows)."""
    lo, hi = ring_ptr[i], ring_ptr[i + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        v = ring_idx[mid]
        if v == j:
            return True
        if v < j:
            lo = mid + 1
        else:
            hi = mid
    return False


@njit(cache=True, inline="always")
def _ring_stencil(ring_ptr, ring_idx, st, is_vt):
    """Whether a stencil joins one-ring neighbours: the VT vertex and a triangle corner, or an end of
    one EE edge and an end of the other."""
    first = 1 if is_vt else 2
    for a in range(first):
        for b in range(first, 4):
            if _adjacent(ring_ptr, ring_idx, st[a], st[b]):
                return True
    return False


@njit(cache=True)
def stencil_separations(idx, is_vt, ring_ptr, ring_idx, separation, neighbour_separation):
    """CCD separation of each stencil (P,): neighbour_separation where the stencil joins one-ring
    neighbours (a VT vertex next to a triangle corner, an EE edge next to the other edge), else
    separation."""
    out = np.full(idx.shape[0], separation)
    for k in range(idx.shape[0]):
        if _ring_stencil(ring_ptr, ring_idx, idx[k], is_vt[k]):
            out[k] = neighbour_separation
    return out


@njit(cache=True, inline="always")
def _edge_slot(edge_keys, a, b):
    """Position of the edge (a < b) in the sorted keys a * V + b (V = len(vertex ids) bound)."""
    key = a * edge_keys[-1] + b
    lo, hi = 0, edge_keys.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if edge_keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def pair_key(a, b, n_b, is_vt):
    """One integer per VT (vertex a, face b of n_b) or EE (edge a, edge b of n_b) pair; VT keys are even."""
    return 2 * (a * n_b + b) + (0 if is_vt else 1)


@njit(cache=True, inline="always")
def pair_stencil(vt, ee, faces, edges, k):
    """(is VT, four vertex ids) of candidate k of the VT pairs (vertex, face) followed by the EE
    pairs (edge, edge)."""
    if k < vt.shape[0]:
        f = vt[k, 1]
        return True, vt[k, 0], faces[f, 0], faces[f, 1], faces[f, 2]
    e1, e2 = ee[k - vt.shape[0], 0], ee[k - vt.shape[0], 1]
    return False, edges[e1, 0], edges[e1, 1], edges[e2, 0], edges[e2, 1]


@njit(cache=True)
def pair_stencils(vt, ee, faces, edges):
    """(P,4) vertex ids and (P,) kinds (True: VT) of the VT pairs followed by the EE pairs."""
    n = vt.shape[0] + ee.shape[0]
    idx = np.empty((n, 4), dtype=np.int64)
    is_vt = np.empty(n, dtype=np.bool_)
    for k in range(n):
        is_vt[k], idx[k, 0], idx[k, 1], idx[k, 2], idx[k, 3] = pair_stencil(vt, ee, faces, edges, k)
    return idx, is_vt


@njit(cache=True)
def proximity_stencils(x, faces, edges, vt, ee, distance, rest_near, ring_ptr, ring_idx, edge_keys, edge_face,
                       vertex_face):
    """Distances and stencils of candidate VT pairs (vertex, face) and EE pairs (edge, edge).

    Returns (idx (P,4), is_vt (P,), weights (P,4), normal (P,3), distance (P,)) of the
    candidates closer than `distance`, one per contact feature; normal points from the second
    primitive to the first. A vertex whose closest point lies on a side or corner of a triangle
    touches every triangle around that feature: only the canonical one (edge_face, vertex_face:
    lowest face index of each edge and vertex; edge_keys sorted a * V + b with V appended) keeps
    it, so a vertex over a sheet gets one pair, not one per triangle of the one-ring below it.
    Pairs with a vertex in the one-ring (ring_ptr, ring_idx) of a vertex of the other primitive,
    or in rest_near (sorted `pair_key`s of the pairs closer than the thickness at rest), are neighbours on the cloth (the two sides of a
    seam or a crease, which cannot keep the whole thickness apart there): they are flagged.
    Returns (idx, is_vt, weights, normal, distance, neighbour).
    """
    n = vt.shape[0] + ee.shape[0]
    idx = np.empty((n, 4), dtype=np.int64)
    kind = np.empty(n, dtype=np.bool_)
    wts = np.empty((n, 4))
    nrm = np.empty((n, 3))
    dist = np.empty(n)
    near = np.empty(n, dtype=np.bool_)
    w = np.empty(4)
    st = np.empty(4, dtype=np.int64)
    m = 0
    for k in range(n):
        is_vt, st[0], st[1], st[2], st[3] = pair_stencil(vt, ee, faces, edges, k)
        f = vt[k, 1] if is_vt else -1
        d = _stencil_distance(x, st, is_vt, w)
        if d >= distance or d <= 1e-12:
            continue
        if is_vt:
            # A closest point on a side or corner is shared by the triangles around it: only the
            # feature's canonical triangle (lowest index) keeps the contact.
            nz = 0
            for j in range(1, 4):
                if abs(w[j]) > 1e-6:
                    nz += 1
            if nz == 2:
                a0, a1 = -1, -1
                for j in range(1, 4):
                    if abs(w[j]) > 1e-6:
                        if a0 < 0:
                            a0 = st[j]
                        else:
                            a1 = st[j]
                if edge_face[_edge_slot(edge_keys, min(a0, a1), max(a0, a1))] != f:
                    continue
            elif nz == 1:
                for j in range(1, 4):
                    if abs(w[j]) > 1e-6 and vertex_face[st[j]] != f:
                        nz = -1
                if nz < 0:
                    continue
        else:
            # Edge pairs whose closest point is an end are vertex-triangle contacts, kept there.
            inside = True
            for j in range(4):
                if abs(w[j]) < 1e-6 or abs(w[j]) > 1.0 - 1e-6:
                    inside = False
            if not inside:
                continue
        neighbours = _ring_stencil(ring_ptr, ring_idx, st, is_vt)
        if not neighbours and rest_near.shape[0]:
            key = pair_key(vt[k, 0], vt[k, 1], faces.shape[0], True) if is_vt else \
                pair_key(ee[k - vt.shape[0], 0], ee[k - vt.shape[0], 1], edges.shape[0], False)
            pos = np.searchsorted(rest_near, key)
            neighbours = pos < rest_near.shape[0] and rest_near[pos] == key
        for c in range(3):
            s = 0.0
            for j in range(4):
                s += w[j] * x[st[j], c]
            nrm[m, c] = s / d
        for j in range(4):
            idx[m, j] = st[j]
            wts[m, j] = w[j]
        kind[m] = is_vt
        dist[m] = d
        near[m] = neighbours
        m += 1
    return idx[:m].copy(), kind[:m].copy(), wts[:m].copy(), nrm[:m].copy(), dist[:m].copy(), near[:m].copy()


@njit(cache=True)
def accd(x0, x1, idx, is_vt, separations, max_iterations):
    """Conservative time of impact in [0, 1] of each stencil moving linearly from x0 to x1.

    A stencil whose distance could fall below its `separations[k]` times its starting distance
    before t = 1 gets the time at which that may first happen (a lower bound); the others
    get 1.0. Returns the times (P,).
    """
    n = idx.shape[0]
    toi = np.ones(n)
    w = np.empty(4)
    xs = np.empty((4, 3))
    dx = np.empty((4, 3))
    st = np.arange(4)
    mean = np.empty(3)
    nrm = np.empty(4)
    for k in range(n):
        mean[:] = 0.0
        for j in range(4):
            for c in range(3):
                xs[j, c] = x0[idx[k, j], c]
                dx[j, c] = x1[idx[k, j], c] - x0[idx[k, j], c]
                mean[c] += 0.25 * dx[j, c]
        for j in range(4):
            s = 0.0
            for c in range(3):
                dx[j, c] -= mean[c]
                s += dx[j, c] * dx[j, c]
            nrm[j] = np.sqrt(s)
        if is_vt[k]:
            lp = nrm[0] + max(nrm[1], max(nrm[2], nrm[3]))
        else:
            lp = max(nrm[0], nrm[1]) + max(nrm[2], nrm[3])
        if lp <= 0.0:
            continue
        # The gap between the two primitives' boxes bounds their distance from below: when the
        # relative motion cannot close (1 - separation) of it, there is nothing to resolve.
        first = 1 if is_vt[k] else 2
        gap2 = 0.0
        for c in range(3):
            alo, ahi = xs[0, c], xs[0, c]
            for j in range(1, first):
                alo, ahi = min(alo, xs[j, c]), max(ahi, xs[j, c])
            blo, bhi = xs[first, c], xs[first, c]
            for j in range(first + 1, 4):
                blo, bhi = min(blo, xs[j, c]), max(bhi, xs[j, c])
            g = max(blo - ahi, alo - bhi, 0.0)
            gap2 += g * g
        separation = separations[k]
        if lp <= (1.0 - separation) * np.sqrt(gap2):
            continue
        d = _stencil_distance(xs, st, is_vt[k], w)
        if d <= 0.0:
            toi[k] = 0.0
            continue
        g = separation * d
        t = 0.0
        tl = (1.0 - separation) * d / lp
        if tl >= 1.0 and max_iterations > 1:
            continue  # the motion cannot close (1 - separation) of the distance: the loop's first step ends it
        it = 0
        while True:
            for j in range(4):
                for c in range(3):
                    xs[j, c] += tl * dx[j, c]
            d = _stencil_distance(xs, st, is_vt[k], w)
            it += 1
            if (t > 0.0 and d < g) or it >= max_iterations:
                toi[k] = t
                break
            t += tl
            if t >= 1.0:
                break
            tl = 0.9 * d / lp
    return toi

