"""Import a user cloth mesh (OBJ or PLY), clean it, optionally remesh or decimate it, place it on the table."""
from __future__ import annotations

import os

import numpy as np

from .mesh_clean import clean_faces, compact, largest_component, merge_vertices
from .mesh_quality import min_angles
from .resample import decimate, remesh

SUPPORTED = (".obj", ".ply")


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
    v, f = merge_vertices(v, f, 1e-8 * diag)
    if v.shape[0] < n_before:
        report.append(f"merged {n_before - v.shape[0]} duplicate vertices")
    f, n_degenerate, n_duplicate = clean_faces(v, f)
    if n_degenerate:
        report.append(f"dropped {n_degenerate} degenerate faces")
    if n_duplicate:
        report.append(f"dropped {n_duplicate} duplicate faces")
    if f.shape[0] == 0:
        raise ValueError(f"mesh file {path}: no faces left after removing degenerate ones")
    v, f, n_unused = compact(v, f)
    if n_unused:
        report.append(f"dropped {n_unused} vertices used by no face")
    v, f, n_stray, stray_v, stray_f = largest_component(v, f)
    if n_stray:
        report.append(f"dropped {n_stray} stray component{'s' if n_stray > 1 else ''} "
                      f"({stray_v} vertices, {stray_f} faces), kept the largest")
    if v.shape[0] < 3:
        raise ValueError(f"mesh file {path}: fewer than 3 vertices left after cleaning")

    if target_vertices is not None and resample == "remesh":
        n_in, n_faces_in = v.shape[0], f.shape[0]
        angle_in = min_angles(v, f)
        try:
            v, f, nsub, tries = remesh(v, f, int(target_vertices))
        except ValueError as exc:
            raise ValueError(f"mesh file {path}: {exc}") from None
        angle = min_angles(v, f)
        report.append(f"remeshed (ACVD, {nsub} subdivisions{f', try {tries}' if tries > 1 else ''}) "
                      f"{n_in} -> {v.shape[0]} vertices, {n_faces_in} -> {f.shape[0]} faces "
                      f"(target {int(target_vertices)}); smallest triangle angle "
                      f"{angle_in.min():.1f} -> {angle.min():.1f} deg, 1st percentile "
                      f"{np.percentile(angle_in, 1):.1f} -> {np.percentile(angle, 1):.1f} deg")
    elif target_vertices is not None and int(target_vertices) < v.shape[0]:
        n_in = v.shape[0]
        v, f = decimate(v, f, int(target_vertices))
        # Decimation can pinch off slivers; the simulator needs one connected sheet.
        v, f, n_stray2, _, _ = largest_component(*compact(v, f)[:2])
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
