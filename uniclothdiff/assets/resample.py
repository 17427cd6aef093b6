"""Resampling a cleaned mesh to a vertex budget: ACVD remeshing (evenly spread vertices, the boundary
loops kept, slivers flipped) or quadric decimation (the file's vertex positions kept, coarser only)."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .mesh_quality import boundary_edges, face_normals, loop_labels, mesh_problem, min_angles


def remesh(v: np.ndarray, f: np.ndarray, target_vertices: int):
    """ACVD-remesh (pyacvd) to about target_vertices well-shaped triangles; keep the boundary loops.

    The source is linearly subdivided until it has at least 30 vertices per cluster, so clusters
    are uniform. A result that is not one manifold sheet with the source's boundary loops
    (ACVD occasionally leaves a non-manifold edge) is retried with another subdivision level or
    cluster count. Returns (vertices, faces, subdivisions, tries).
    """
    import warnings

    import pyacvd
    import pyvista as pv

    n_loops = int(loop_labels(len(v), boundary_edges(f)).max()) + 1
    nsub = 0  # each linear subdivision quadruples the faces and about quadruples the vertices
    while len(v) * 4 ** nsub < 30 * target_vertices and len(v) * 4 ** (nsub + 1) <= 4_000_000:
        nsub += 1
    if len(v) * 4 ** nsub < 2 * target_vertices:
        raise ValueError(f"remeshing to {target_vertices} vertices needs a finer source than "
                         f"{len(v)} vertices")
    tries = [(nsub, target_vertices), (nsub + 1, target_vertices), (nsub, target_vertices + 1),
             (nsub + 1, target_vertices + 1), (max(nsub - 1, 0), target_vertices)]
    problem = None
    for k, (sub, nclus) in enumerate(tries, 1):
        src = pv.PolyData(v.astype(np.float64), np.column_stack([np.full(len(f), 3), f]).ravel())
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # pyacvd 0.4 uses a deprecated pyvista accessor
                clus = pyacvd.Clustering(src)
                if sub:
                    clus.subdivide(sub)
                clus.cluster(nclus)
                out = clus.create_mesh()
        except Exception as exc:  # a failed clustering is one more try, reported if it is the last
            problem = f"a clustering error: {type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}"
            continue
        rv = np.asarray(out.points, dtype=np.float64)
        rf = np.asarray(out.faces, dtype=np.int64).reshape(-1, 4)[:, 1:]
        problem = mesh_problem(rv, rf, n_loops)
        if problem is None:
            n0 = face_normals(rv, rf)
            rv = _relax(rv.copy(), rf, v, f)
            folded = int(((face_normals(rv, rf) * n0).sum(axis=1) <= 0).sum())
            if folded:
                problem = f"{folded} faces folded over by the boundary fit"
                continue
            rf = _flip_slivers(rv, rf)
            problem = mesh_problem(rv, rf, n_loops)
            if problem is None:
                return rv, rf, sub, k
    raise ValueError(f"remeshing to {target_vertices} vertices failed after {len(tries)} tries "
                     f"(last result had {problem})")


def _relax(v: np.ndarray, f: np.ndarray, src_v: np.ndarray, src_f: np.ndarray, iterations: int = 5):
    """Put the remeshed boundary back on the source boundary and even out the vertex spacing.

    ACVD places boundary vertices at cluster centroids, about half an edge inside the source
    boundary. Each iteration moves interior vertices towards their neighbours' centroid within
    their tangent plane (so they stay on the surface to second order, and cannot jump to a nearby
    layer), and boundary vertices towards their two boundary neighbours, projected back onto the
    source boundary loop they belong to; source corners (turns above 45 degrees) stay pinned.
    """
    n = len(v)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.float64)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    be = boundary_edges(f)
    if be.size == 0:
        loop = -np.ones(n, dtype=np.int64)
        bnd = sp.csr_matrix((n, n))
    else:
        bnd = sp.coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n)).tocsr()
        bnd = bnd + bnd.T
        loop = loop_labels(n, be)
    on_b = loop >= 0
    # Match every remeshed boundary loop to the source loop its vertices lie closest to.
    sbe = boundary_edges(src_f)
    sloop = loop_labels(len(src_v), sbe)[sbe[:, 0]]
    sa, sb = src_v[sbe[:, 0]], src_v[sbe[:, 1]]
    segs = {}
    pinned = np.zeros(n, dtype=bool)
    if on_b.any():
        mid = 0.5 * (sa + sb)
        near = sloop[cKDTree(mid).query(v[on_b])[1]]
        for k in range(int(loop.max()) + 1):
            members = np.flatnonzero(loop == k)
            src_k = np.bincount(near[loop[on_b] == k]).argmax()
            segs[k] = (sa[sloop == src_k], sb[sloop == src_k], members)
            v[members] = _closest_on_segments(v[members], *segs[k][:2])
        # Source corners: vertices whose two boundary edges turn by more than 45 degrees.
        sn = len(src_v)
        sadj = sp.coo_matrix((np.ones(2 * len(sbe)), (sbe.ravel(), sbe[:, ::-1].ravel())), shape=(sn, sn))
        sadj = sadj.tocsr()
        corners = []
        for i in np.unique(sbe):
            nb = sadj.indices[sadj.indptr[i]:sadj.indptr[i + 1]]
            if len(nb) == 2:
                d0, d1 = src_v[i] - src_v[nb[0]], src_v[nb[1]] - src_v[i]
                c = d0 @ d1 / max(np.linalg.norm(d0) * np.linalg.norm(d1), 1e-300)
                if c < np.cos(np.radians(45.0)):
                    corners.append(i)
        bidx = np.flatnonzero(on_b)
        if corners:
            _, j = cKDTree(v[bidx]).query(src_v[corners])
            for corner, vi in zip(corners, bidx[j]):
                if not pinned[vi]:
                    v[vi], pinned[vi] = src_v[corner], True
    bdeg = np.maximum(np.asarray(bnd.sum(axis=1)).ravel(), 1.0)
    inner = ~on_b
    for _ in range(iterations):
        mesh_n = np.zeros_like(v)
        fn = face_normals(v, f)
        for c in range(3):
            np.add.at(mesh_n, f[:, c], fn)
        mesh_n /= np.maximum(np.linalg.norm(mesh_n, axis=1, keepdims=True), 1e-300)
        step = (adj @ v) / deg[:, None] - v
        step -= (step * mesh_n).sum(axis=1, keepdims=True) * mesh_n
        target = (bnd @ v) / bdeg[:, None]
        v[inner] += step[inner]
        for k, (a, b, members) in segs.items():
            free = members[~pinned[members]]
            v[free] = _closest_on_segments(0.5 * (v[free] + target[free]), a, b)
    return v


def _flip_slivers(v: np.ndarray, f: np.ndarray, below_deg: float = 20.0, passes: int = 3) -> np.ndarray:
    """Flip the longest edge of triangles with an angle under below_deg where that shapes them better.

    A flip is taken only for an interior edge whose flipped diagonal is not an edge already, when
    the pair's smallest angle grows and neither new triangle turns against the old pair's normal.
    """
    f = f.copy()
    for _ in range(passes):
        ang = min_angles(v, f)
        bad = np.flatnonzero(ang < below_deg)
        if bad.size == 0:
            break
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        owner = {}
        for i, (a, b) in enumerate(map(tuple, e)):
            owner.setdefault((a, b), []).append(i % len(f))
        changed = False
        for t in bad[np.argsort(ang[bad])]:
            p = v[f[t]]
            lengths = [np.linalg.norm(p[(k + 1) % 3] - p[k]) for k in range(3)]
            k = int(np.argmax(lengths))
            a, b = int(f[t, k]), int(f[t, (k + 1) % 3])
            pair = owner.get((min(a, b), max(a, b)), [])
            if len(pair) != 2:
                continue
            u = pair[0] if pair[1] == t else pair[1]
            c = int(f[t, (k + 2) % 3])
            d = int(next(x for x in f[u] if x != a and x != b))
            if (min(c, d), max(c, d)) in owner or c == d:
                continue
            # t = (a, b, c) in its winding; the flipped pair keeps that orientation.
            new = np.array([[a, d, c], [d, b, c]])
            old_n = face_normals(v, f[[t, u]]).sum(axis=0)
            if (face_normals(v, new) @ old_n <= 0).any():
                continue
            if min_angles(v, new).min() <= min(min_angles(v, f[[t, u]]).min(), 180.0):
                continue
            for x, y in ((a, b), (b, c), (c, a)):
                owner[(min(x, y), max(x, y))].remove(t)
            fu = f[u]
            for x, y in ((fu[0], fu[1]), (fu[1], fu[2]), (fu[2], fu[0])):
                owner[(min(x, y), max(x, y))].remove(u)
            f[t], f[u] = new
            for i in (t, u):
                for x, y in ((f[i, 0], f[i, 1]), (f[i, 1], f[i, 2]), (f[i, 2], f[i, 0])):
                    owner.setdefault((min(x, y), max(x, y)), []).append(i)
            owner.pop((min(a, b), max(a, b)), None)
            changed = True
        if not changed:
            break
    return f


def _closest_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray, chunk: int = 64) -> np.ndarray:
    """Closest point to each p on the union of segments a[i]-b[i] (brute force, in chunks)."""
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    out = np.empty_like(p)
    for s in range(0, len(p), chunk):
        q = p[s:s + chunk, None, :]
        t = np.clip(((q - a[None]) * ab[None]).sum(axis=-1) / ab2[None], 0.0, 1.0)
        foot = a[None] + t[..., None] * ab[None]
        k = np.linalg.norm(foot - q, axis=-1).argmin(axis=1)
        out[s:s + chunk] = foot[np.arange(len(k)), k]
    return out


def decimate(v: np.ndarray, f: np.ndarray, target_vertices: int):
    """Quadric-decimate towards target_vertices, correcting the triangle budget from the result."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v.astype(np.float64)),
                                     o3d.utility.Vector3iVector(f.astype(np.int32)))
    # open3d budgets triangles, not vertices; F/V is fairly stable, so rescale and retry.
    ratio = f.shape[0] / max(v.shape[0], 1)
    best = None
    for _ in range(4):
        out = mesh.simplify_quadric_decimation(max(1, int(round(ratio * target_vertices))))
        out.remove_degenerate_triangles()
        out.remove_duplicated_triangles()
        out.remove_unreferenced_vertices()
        nv = len(out.vertices)
        if best is None or abs(nv - target_vertices) < abs(len(best.vertices) - target_vertices):
            best = out
        if nv == 0 or abs(nv - target_vertices) <= 0.05 * target_vertices:
            break
        ratio *= target_vertices / nv
    return np.asarray(best.vertices, dtype=np.float64), np.asarray(best.triangles, dtype=np.int64)
