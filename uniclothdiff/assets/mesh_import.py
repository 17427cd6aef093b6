"""Import a user cloth mesh (OBJ or PLY), clean it, optionally decimate it and place it on the table."""
from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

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


def load_user_mesh(path, target_vertices: int | None = None, scale: float = 1.0):
    """Load, clean, optionally decimate and place a user mesh; return (vertices, faces, report)."""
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

    if target_vertices is not None and int(target_vertices) < v.shape[0]:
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
