"""Compiled inner loops of the cloth step (numba): local projections, contact updates, broad phase.

These run several times per time step over every edge, contact and pair; written as
plain loops they avoid the per-call overhead that dominates numpy at cloth sizes.
"""
from __future__ import annotations

import numpy as np
from numba import njit

# Contact stiffness is 1 / (an upper bound of the compliance), so the Jacobi iteration matrix has
# its spectrum in (0, 1]; over-relaxation below 2 stays convergent and speeds up the slow modes.
OVER_RELAX = 1.6


@njit(cache=True, inline="always")
def _polar_2(F, out_u, out_s, out_v):
    """Thin SVD of a 3x2 matrix F = U diag(s) V^T (s descending), from the 2x2 eigenproblem of F^T F."""
    a = F[0, 0] * F[0, 0] + F[1, 0] * F[1, 0] + F[2, 0] * F[2, 0]
    b = F[0, 0] * F[0, 1] + F[1, 0] * F[1, 1] + F[2, 0] * F[2, 1]
    d = F[0, 1] * F[0, 1] + F[1, 1] * F[1, 1] + F[2, 1] * F[2, 1]
    half = 0.5 * (a + d)
    disc = np.sqrt(max(0.25 * (a - d) * (a - d) + b * b, 0.0))
    l1, l2 = half + disc, max(half - disc, 0.0)
    if abs(b) > 1e-30:
        v0, v1 = l1 - d, b
    elif a >= d:
        v0, v1 = 1.0, 0.0
    else:
        v0, v1 = 0.0, 1.0
    nv = np.sqrt(v0 * v0 + v1 * v1)
    v0, v1 = v0 / nv, v1 / nv
    out_v[0, 0], out_v[1, 0], out_v[0, 1], out_v[1, 1] = v0, v1, -v1, v0
    s1, s2 = np.sqrt(l1), np.sqrt(l2)
    out_s[0], out_s[1] = s1, s2
    for c in range(3):
        out_u[c, 0] = (F[c, 0] * v0 + F[c, 1] * v1) / max(s1, 1e-30)
    if s2 > 1e-9 * max(s1, 1e-30):
        for c in range(3):
            out_u[c, 1] = (F[c, 0] * -v1 + F[c, 1] * v0) / s2
    else:  # a collapsed triangle: any direction orthogonal to the first one
        k = 0
        for c in range(1, 3):
            if abs(out_u[c, 0]) < abs(out_u[k, 0]):
                k = c
        e = np.zeros(3)
        e[k] = 1.0
        dot = e[0] * out_u[0, 0] + e[1] * out_u[1, 0] + e[2] * out_u[2, 0]
        for c in range(3):
            e[c] -= dot * out_u[c, 0]
        ne = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        for c in range(3):
            out_u[c, 1] = e[c] / ne


@njit(cache=True, inline="always")
def _deformation(x, f, G, t, F):
    for c in range(3):
        for m in range(2):
            F[c, m] = (x[f[t, 0], c] * G[t, 0, m] + x[f[t, 1], c] * G[t, 1, m] + x[f[t, 2], c] * G[t, 2, m])


@njit(cache=True)
def stretch_rhs(x, faces, G, weight, base, out):
    """out = base + sum_t w_t G_t P_t^T with P_t the triangle's deformation gradient projected to a rotation."""
    out[:] = base
    F = np.empty((3, 2))
    U = np.empty((3, 2))
    S = np.empty(2)
    V = np.empty((2, 2))
    for t in range(faces.shape[0]):
        _deformation(x, faces, G, t, F)
        _polar_2(F, U, S, V)
        w = weight[t]
        for c in range(3):
            p0 = U[c, 0] * V[0, 0] + U[c, 1] * V[0, 1]
            p1 = U[c, 0] * V[1, 0] + U[c, 1] * V[1, 1]
            for k in range(3):
                out[faces[t, k], c] += w * (p0 * G[t, k, 0] + p1 * G[t, k, 1])


@njit(cache=True)
def limit_strain(x, faces, G, Dm, inv_mass, max_stretch, sweeps, plane_p, plane_n, has_plane):
    """Gauss-Seidel strain limiting: no triangle's principal stretch above 1 + max_stretch (in place).

    Each violating triangle is reshaped to its clamped deformation gradient, the correction
    shared by inverse mass (a pinned vertex, inverse mass 0, does not move). A vertex with a rigid
    contact (has_plane: its half-space through plane_p with outward normal plane_n) is put back on
    it at once, inside the same loop, so that limiting and contact do not undo each other at a
    table's edge. Stops once within the limit; returns the largest principal stretch found in the
    last sweep.
    """
    F = np.empty((3, 2))
    U = np.empty((3, 2))
    S = np.empty(2)
    V = np.empty((2, 2))
    q = np.empty((3, 3))
    smax = 1.0 + max_stretch
    worst = 0.0
    for _ in range(sweeps):
        worst = 0.0
        for t in range(faces.shape[0]):
            _deformation(x, faces, G, t, F)
            _polar_2(F, U, S, V)
            worst = max(worst, S[0])
            if S[0] <= smax:
                continue
            s0, s1 = min(S[0], smax), min(S[1], smax)
            # Target edge vectors F' Dm, F' = U diag(s) V^T; vertex 0 at the origin.
            for c in range(3):
                a0 = U[c, 0] * s0 * V[0, 0] + U[c, 1] * s1 * V[0, 1]
                a1 = U[c, 0] * s0 * V[1, 0] + U[c, 1] * s1 * V[1, 1]
                q[0, c] = 0.0
                q[1, c] = a0 * Dm[t, 0, 0] + a1 * Dm[t, 1, 0]
                q[2, c] = a0 * Dm[t, 0, 1] + a1 * Dm[t, 1, 1]
            wsum = 0.0
            for k in range(3):
                wsum += inv_mass[faces[t, k]]
            if wsum <= 0.0:
                continue
            for c in range(3):
                # Translation that keeps the mass-weighted centre (pinned vertices stay put).
                num, den = 0.0, 0.0
                for k in range(3):
                    im = inv_mass[faces[t, k]]
                    wk = 1.0 / im if im > 0.0 else 1e30
                    num += wk * (x[faces[t, k], c] - q[k, c])
                    den += wk
                shift = num / den
                for k in range(3):
                    if inv_mass[faces[t, k]] > 0.0:
                        x[faces[t, k], c] = q[k, c] + shift
            for k in range(3):
                i = faces[t, k]
                if has_plane[i] and inv_mass[i] > 0.0:
                    gap = 0.0
                    for c in range(3):
                        gap += (x[i, c] - plane_p[i, c]) * plane_n[i, c]
                    if gap < 0.0:
                        for c in range(3):
                            x[i, c] -= gap * plane_n[i, c]
        if worst <= smax:
            break
    return worst


@njit(cache=True)
def contact_update(x, x0, idx, normal, surface, slide, compliance, friction, lam, tangential, force):
    """Projected Jacobi update of normal (Signorini) and Coulomb friction forces; adds them to force.

    compliance[i] is the displacement of node i per unit force on the active contacts (from the
    prefactored system), so a single contact is resolved in one update. Returns the deepest
    penetration at x (m, >= 0).
    """
    deepest = 0.0
    for k in range(idx.shape[0]):
        i = idx[k]
        d = OVER_RELAX / compliance[i]
        nx, ny, nz = normal[k, 0], normal[k, 1], normal[k, 2]
        gap = (x[i, 0] - surface[k, 0]) * nx + (x[i, 1] - surface[k, 1]) * ny + (x[i, 2] - surface[k, 2]) * nz
        deepest = max(deepest, -gap)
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
    return deepest


@njit(cache=True)
def stencil_update(x, x0, idx, w, normal, thickness, compliance, friction, lam, tangential, force):
    """Projected Jacobi update of self-collision stencil forces (repulsion + Coulomb friction).

    The stencil's relative vector r = sum_k w_k x_k must keep n . r >= thickness[k]; its
    compliance is sum_k |w_k| compliance[idx_k], an upper bound of the true one. Returns the
    deepest violation of the thickness at x (m, >= 0).
    """
    deepest = 0.0
    for k in range(idx.shape[0]):
        comp = 0.0
        r0 = r1 = r2 = 0.0
        s0 = s1 = s2 = 0.0
        for j in range(4):
            v = idx[k, j]
            comp += abs(w[k, j]) * compliance[v]
            r0 += w[k, j] * x[v, 0]
            r1 += w[k, j] * x[v, 1]
            r2 += w[k, j] * x[v, 2]
            s0 += w[k, j] * (x[v, 0] - x0[v, 0])
            s1 += w[k, j] * (x[v, 1] - x0[v, 1])
            s2 += w[k, j] * (x[v, 2] - x0[v, 2])
        nx, ny, nz = normal[k, 0], normal[k, 1], normal[k, 2]
        gap = r0 * nx + r1 * ny + r2 * nz - thickness[k]
        deepest = max(deepest, -gap)
        d = OVER_RELAX / comp
        lk = max(0.0, lam[k] - d * gap)
        lam[k] = lk
        sn = s0 * nx + s1 * ny + s2 * nz
        tx = tangential[k, 0] - d * (s0 - sn * nx)
        ty = tangential[k, 1] - d * (s1 - sn * ny)
        tz = tangential[k, 2] - d * (s2 - sn * nz)
        tn = np.sqrt(tx * tx + ty * ty + tz * tz)
        limit = friction * lk
        scale = 0.0 if lk <= 0.0 else (1.0 if tn <= limit else limit / max(tn, 1e-12))
        tangential[k, 0] = tx * scale
        tangential[k, 1] = ty * scale
        tangential[k, 2] = tz * scale
        fx, fy, fz = lk * nx + tx * scale, lk * ny + ty * scale, lk * nz + tz * scale
        for j in range(4):
            v = idx[k, j]
            force[v, 0] += w[k, j] * fx
            force[v, 1] += w[k, j] * fy
            force[v, 2] += w[k, j] * fz
    return deepest


@njit(cache=True)
def stencil_load(x, idx, w, normal, thickness, lam, out):
    """Add the |weights| of the stencils that act (force on, or closer than their thickness) to out (V,)."""
    for k in range(idx.shape[0]):
        on = lam[k] > 0.0
        if not on:
            gap = -thickness[k]
            for j in range(4):
                v = idx[k, j]
                gap += w[k, j] * (x[v, 0] * normal[k, 0] + x[v, 1] * normal[k, 1] + x[v, 2] * normal[k, 2])
            on = gap < 0.0
        if on:
            for j in range(4):
                out[idx[k, j]] += abs(w[k, j])


@njit(cache=True)
def stencil_project(x, idx, w, normal, min_gap, inv_mass, sweeps, pushed):
    """Gauss-Seidel separation of stencils closer than their min_gap (P,) along their normal (in place).

    Adds each stencil's correction (m) to pushed; returns the worst gap left (m, <= 0 when
    some stencil is still too close)."""
    worst = 0.0
    for _ in range(sweeps):
        worst = 0.0
        for k in range(idx.shape[0]):
            gap = -min_gap[k]
            den = 0.0
            for j in range(4):
                v = idx[k, j]
                den += w[k, j] * w[k, j] * inv_mass[v]
                for c in range(3):
                    gap += w[k, j] * x[v, c] * normal[k, c]
            if gap >= 0.0 or den <= 0.0:
                continue
            worst = min(worst, gap)
            pushed[k] -= gap
            for j in range(4):
                v = idx[k, j]
                s = -gap * w[k, j] * inv_mass[v] / den
                for c in range(3):
                    x[v, c] += s * normal[k, c]
        if worst >= 0.0:
            break
    return worst


@njit(cache=True)
def rotate_ring_vectors(x, rest, verts, ring_ptr, ring_idx, rest_vectors):
    """Each rest vector of verts turned by the best-fit rotation (Kabsch) of the vertex's one-ring."""
    out = np.empty((verts.shape[0], 3))
    for k in range(verts.shape[0]):
        i = verts[k]
        h = np.zeros((3, 3))
        for a in range(ring_ptr[k], ring_ptr[k + 1]):
            j = ring_idx[a]
            for r in range(3):
                for c in range(3):
                    h[r, c] += (rest[j, r] - rest[i, r]) * (x[j, c] - x[i, c])
        u, _, vt = np.linalg.svd(h)
        rot = vt.T @ u.T
        if np.linalg.det(rot) < 0.0:
            for r in range(3):
                vt[2, r] = -vt[2, r]
            rot = vt.T @ u.T
        for c in range(3):
            out[k, c] = rot[c, 0] * rest_vectors[k, 0] + rot[c, 1] * rest_vectors[k, 1] + rot[c, 2] * rest_vectors[k, 2]
    return out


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
