"""Import a user cloth mesh (OBJ or PLY), clean it, optionally remesh or decimate it, place it on the table."""
from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

SUPPORTED = (".obj", ".ply")


def _merge_vertices(v: np.ndarray, f: np.ndarray, tol: float):
    """Weld vertices closer than tol (by grid snapping) and remap faces."""
    # Snapping relative to the bbox corner keeps the integer keys small for meshes far from 0.
    key = np.round((v - v.min(axis=0)) / tol).astype(np.int64) if tol > 0 else v
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    # Keep the first occurrence's exact coordinates and the file's vertex order.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return v[first[order]], rank[inverse.reshape(-1)][f]


def _clean_faces(v: np.ndarray, f: np.ndarray):
    """Drop faces with repeated corners, zero area or a duplicate vertex set."""
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300) if len(v) else 1.0
    flat = area2 <= 1e-14 * scale * scale
    keep = ~(repeated | flat)
    n_degenerate = int((~keep).sum())
    f = f[keep]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    n_duplicate = f.shape[0] - first.size
    return f[np.sort(first)], n_degenerate, n_duplicate


def _compact(v: np.ndarray, f: np.ndarray):
    """Remove vertices no face references and renumber the faces."""
    used = np.zeros(v.shape[0], dtype=bool)
    used[f.ravel()] = True
    remap = -np.ones(v.shape[0], dtype=np.int64)
    remap[used] = np.arange(int(used.sum()))
    return v[used], remap[f], int((~used).sum())


def _largest_component(v: np.ndarray, f: np.ndarray):
    """Keep the connected component with the most vertices; return what was dropped."""
    n = v.shape[0]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    n_comp, label = connected_components(g, directed=False)
    if n_comp <= 1:
        return v, f, 0, 0, 0
    sizes = np.bincount(label, minlength=n_comp)
    # Ties go to the lowest label, i.e. the component that appears first in the file.
    best = int(np.argmax(sizes))
    keep_face = label[f[:, 0]] == best
    v2, f2, dropped_v = _compact(v, f[keep_face])
    return v2, f2, n_comp - 1, dropped_v, int((~keep_face).sum())


def _decimate(v: np.ndarray, f: np.ndarray, target_vertices: int):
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


def _boundary_edges(f: np.ndarray) -> np.ndarray:
    """Undirected edges (sorted pairs) used by exactly one face."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    u, counts = np.unique(e, axis=0, return_counts=True)
    return u[counts == 1].reshape(-1, 2)


def _loop_labels(n: int, be: np.ndarray) -> np.ndarray:
    """Label each vertex by the boundary loop it lies on (-1 for interior vertices)."""
    label = -np.ones(n, dtype=np.int64)
    if be.size:
        g = sp.coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
        _, comp = connected_components(g, directed=False)
        on = np.unique(be)
        _, label[on] = np.unique(comp[on], return_inverse=True)
    return label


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


def _mesh_problem(v: np.ndarray, f: np.ndarray, n_loops: int) -> str | None:
    """Why (v, f) is not a clean cloth sheet with n_loops boundary loops, or None if it is."""
    import open3d as o3d

    if len(f) == 0:
        return "no faces"
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v.astype(np.float64)),
                                  o3d.utility.Vector3iVector(f.astype(np.int32)))
    if not m.is_edge_manifold(allow_boundary_edges=True):
        return "an edge with more than two faces"
    if not m.is_vertex_manifold():
        return "a non-manifold vertex"
    loops = int(_loop_labels(len(v), _boundary_edges(f)).max()) + 1
    if loops != n_loops:
        return f"{loops} boundary loops instead of {n_loops}"
    if _largest_component(v, f)[2]:
        return "more than one connected component"
    return None


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unnormalised face normals (twice the area vector)."""
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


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
    be = _boundary_edges(f)
    if be.size == 0:
        loop = -np.ones(n, dtype=np.int64)
        bnd = sp.csr_matrix((n, n))
    else:
        bnd = sp.coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n)).tocsr()
        bnd = bnd + bnd.T
        loop = _loop_labels(n, be)
    on_b = loop >= 0
    # Match every remeshed boundary loop to the source loop its vertices lie closest to.
    sbe = _boundary_edges(src_f)
    sloop = _loop_labels(len(src_v), sbe)[sbe[:, 0]]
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
        fn = _face_normals(v, f)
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
        ang = _min_angles(v, f)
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
            old_n = _face_normals(v, f[[t, u]]).sum(axis=0)
            if (_face_normals(v, new) @ old_n <= 0).any():
                continue
            if _min_angles(v, new).min() <= min(_min_angles(v, f[[t, u]]).min(), 180.0):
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


def _remesh(v: np.ndarray, f: np.ndarray, target_vertices: int):
    """ACVD-remesh (pyacvd) to about target_vertices well-shaped triangles; keep the boundary loops.

    The source is linearly subdivided until it has at least 30 vertices per cluster, so clusters
    are uniform. A result that is not one manifold sheet with the source's boundary loops
    (ACVD occasionally leaves a non-manifold edge) is retried with another subdivision level or
    cluster count. Returns (vertices, faces, subdivisions, tries).
    """
    import warnings

    import pyacvd
    import pyvista as pv

    n_loops = int(_loop_labels(len(v), _boundary_edges(f)).max()) + 1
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
        problem = _mesh_problem(rv, rf, n_loops)
        if problem is None:
            n0 = _face_normals(rv, rf)
            rv = _relax(rv.copy(), rf, v, f)
            folded = int(((_face_normals(rv, rf) * n0).sum(axis=1) <= 0).sum())
            if folded:
                problem = f"{folded} faces folded over by the boundary fit"
                continue
            rf = _flip_slivers(rv, rf)
            problem = _mesh_problem(rv, rf, n_loops)
            if problem is None:
                return rv, rf, sub, k
    raise ValueError(f"remeshing to {target_vertices} vertices failed after {len(tries)} tries "
                     f"(last result had {problem})")


def _min_angles(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Smallest interior angle of each triangle, in degrees."""
    p = v[f].astype(np.float64)
    out = []
    for i in range(3):
        d1, d2 = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
        c = (d1 * d2).sum(axis=1) / np.maximum(np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1), 1e-300)
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.min(out, axis=0)


def _read(path: str):
    """Load raw vertices and triangles with trimesh, turning its failures into ValueError."""
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        msg = (str(exc).splitlines() or [""])[0]
        raise ValueError(f"mesh file {path}: could not be parsed ({type(exc).__name__}: {msg})") from None
    v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64)
    if f.size == 0:
        raise ValueError(f"mesh file {path}: contains no faces")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"mesh file {path}: faces were not triangulated (shape {f.shape})")
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(f"mesh file {path}: face indices point past the {v.shape[0]} vertices")
    return v, f


RESAMPLE = ("remesh", "decimate")


def load_user_mesh(path, target_vertices: int | None = None, scale: float = 1.0,
                   resample: str = "remesh"):
    """Load, clean, optionally resample and place a user mesh; return (vertices, faces, report).

    With target_vertices, resample "remesh" rebuilds the mesh from about that many evenly
    spread vertices (ACVD), coarser or finer than the file, with well-shaped triangles and the
    boundary loops kept; "decimate" (quadric, only ever coarsens) keeps the file's vertex
    positions but can leave slivers.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise ValueError(f"mesh file {path}: does not exist")
    if ext not in SUPPORTED:
        raise ValueError(f"mesh file {path}: unsupported extension '{ext}' (use {', '.join(SUPPORTED)})")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"mesh file {path}: scale must be finite and > 0, got {scale}")
    if target_vertices is not None and int(target_vertices) < 3:
        raise ValueError(f"mesh file {path}: target_vertices must be >= 3, got {target_vertices}")
    if resample not in RESAMPLE:
        raise ValueError(f"mesh file {path}: resample must be one of {', '.join(RESAMPLE)}, got {resample!r}")

    v, f = _read(path)
    if not np.isfinite(v).all():
        raise ValueError(f"mesh file {path}: contains non-finite vertex coordinates")
    v = v * float(scale)
    name = os.path.basename(path)
    report = [f"{name}: read {v.shape[0]} vertices, {f.shape[0]} triangles"]

    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    n_before = v.shape[0]
    v, f = _merge_vertices(v, f, 1e-8 * diag)
    if v.shape[0] < n_before:
        report.append(f"merged {n_before - v.shape[0]} duplicate vertices")
    f, n_degenerate, n_duplicate = _clean_faces(v, f)
    if n_degenerate:
        report.append(f"dropped {n_degenerate} degenerate faces")
    if n_duplicate:
        report.append(f"dropped {n_duplicate} duplicate faces")
    if f.shape[0] == 0:
        raise ValueError(f"mesh file {path}: no faces left after removing degenerate ones")
    v, f, n_unused = _compact(v, f)
    if n_unused:
        report.append(f"dropped {n_unused} vertices used by no face")
    v, f, n_stray, stray_v, stray_f = _largest_component(v, f)
    if n_stray:
        report.append(f"dropped {n_stray} stray component{'s' if n_stray > 1 else ''} "
                      f"({stray_v} vertices, {stray_f} faces), kept the largest")
    if v.shape[0] < 3:
        raise ValueError(f"mesh file {path}: fewer than 3 vertices left after cleaning")

    if target_vertices is not None and resample == "remesh":
        n_in, n_faces_in = v.shape[0], f.shape[0]
        angle_in = _min_angles(v, f)
        try:
            v, f, nsub, tries = _remesh(v, f, int(target_vertices))
        except ValueError as exc:
            raise ValueError(f"mesh file {path}: {exc}") from None
        angle = _min_angles(v, f)
        report.append(f"remeshed (ACVD, {nsub} subdivisions{f', try {tries}' if tries > 1 else ''}) "
                      f"{n_in} -> {v.shape[0]} vertices, {n_faces_in} -> {f.shape[0]} faces "
                      f"(target {int(target_vertices)}); smallest triangle angle "
                      f"{angle_in.min():.1f} -> {angle.min():.1f} deg, 1st percentile "
                      f"{np.percentile(angle_in, 1):.1f} -> {np.percentile(angle, 1):.1f} deg")
    elif target_vertices is not None and int(target_vertices) < v.shape[0]:
        n_in = v.shape[0]
        v, f = _decimate(v, f, int(target_vertices))
        # Decimation can pinch off slivers; the simulator needs one connected sheet.
        v, f, n_stray2, _, _ = _largest_component(*_compact(v, f)[:2])
        if v.shape[0] < 3 or f.shape[0] == 0:
            raise ValueError(f"mesh file {path}: decimation to {target_vertices} vertices left no mesh")
        report.append(f"decimated {n_in} -> {v.shape[0]} vertices, {f.shape[0]} faces "
                      f"(target {int(target_vertices)})"
                      + (f", dropped {n_stray2} pinched-off pieces" if n_stray2 else ""))

    lo, hi = v.min(axis=0), v.max(axis=0)
    v = v - np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    report.append(f"placed centred in xy with lowest point at z=0; extent "
                  f"{hi[0] - lo[0]:.4g} x {hi[1] - lo[1]:.4g} x {hi[2] - lo[2]:.4g} m")
    return v.astype(np.float32), f.astype(np.int64), report
