"""Cloth template: rest mesh, derived topology, lumped mass and patch partition, with .npz I/O.

A saved template is a plain zip of .npy members, written deterministically so that
identical templates give byte-identical files (and so stable content hashes).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np

from ..data.npz import write_npz
from .patches import patch_partition

_ARRAYS = {  # field -> (dtype, trailing shape)
    "vertices": (np.float32, (3,)),
    "faces": (np.int64, (3,)),
    "edges": (np.int64, (2,)),
    "boundary": (np.int64, ()),
    "mass": (np.float32, ()),
    "patch_centres": (np.int64, ()),
    "patch_of_vertex": (np.int64, ()),
    "layer": (np.int8, ()),
}


@dataclass(frozen=True, eq=False)
class Template:
    """A cloth rest mesh with everything the simulator and the learners derive from it."""

    name: str
    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    edges: np.ndarray
    boundary: np.ndarray
    mass: np.ndarray
    patch_centres: np.ndarray
    patch_of_vertex: np.ndarray
    layer: np.ndarray
    report: tuple[str, ...] = ()

    def __post_init__(self):
        for key, value in _validated(self.__dict__).items():
            object.__setattr__(self, key, value)

    @property
    def n_vertices(self) -> int:
        """Number of mesh vertices."""
        return int(self.vertices.shape[0])

    @property
    def n_patches(self) -> int:
        """Number of patches in the partition."""
        return int(self.patch_centres.shape[0])

    def __eq__(self, other):
        if not isinstance(other, Template):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    __hash__ = None  # arrays make value hashing meaningless


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    return a == b


def _validated(d: dict) -> dict:
    """Check shapes, dtypes and index ranges; return frozen, correctly typed copies."""
    out = {}
    for key in ("name", "kind"):
        if not isinstance(d.get(key), str):
            raise ValueError(f"field '{key}' must be a string, got {type(d.get(key)).__name__}")
        out[key] = d[key]
    rep = d.get("report", ())
    if isinstance(rep, str) or not all(isinstance(s, str) for s in rep):
        raise ValueError("field 'report' must be a sequence of strings")
    out["report"] = tuple(rep)

    for key, (dtype, tail) in _ARRAYS.items():
        a = np.asarray(d.get(key))
        if a.ndim != 1 + len(tail) or a.shape[1:] != tail:
            expect = "(N," + ",".join(map(str, tail)) + ")"
            raise ValueError(f"field '{key}' has shape {a.shape}, expected {expect}")
        want_float = np.issubdtype(dtype, np.floating)
        ok_kind = a.dtype.kind == "f" if want_float else a.dtype.kind in "iu"
        if a.size and not ok_kind and not (a.dtype.kind in "iu" and want_float):
            raise ValueError(f"field '{key}' has dtype {a.dtype}, expected {np.dtype(dtype)}")
        if not want_float and a.size and (a.min() < np.iinfo(dtype).min or a.max() > np.iinfo(dtype).max):
            raise ValueError(f"field '{key}' has values outside the range of {np.dtype(dtype)}")
        a = np.array(a, dtype=dtype)
        a.setflags(write=False)  # a frozen template must not be mutated through its arrays
        out[key] = a

    nv, npatch = out["vertices"].shape[0], out["patch_centres"].shape[0]
    if nv < 3 or out["faces"].shape[0] < 1:
        raise ValueError("field 'faces' must hold at least one triangle over at least 3 vertices")
    if not np.isfinite(out["vertices"]).all():
        raise ValueError("field 'vertices' holds non-finite coordinates")
    for key in ("faces", "edges", "boundary", "patch_centres"):
        a = out[key]
        if a.size and (a.min() < 0 or a.max() >= nv):
            raise ValueError(f"field '{key}' holds vertex indices outside [0, {nv})")
    for key in ("mass", "patch_of_vertex", "layer"):
        if out[key].shape[0] != nv:
            raise ValueError(f"field '{key}' has {out[key].shape[0]} entries for {nv} vertices")
    m = out["mass"]
    if not (np.isfinite(m).all() and (m > 0).all()):
        raise ValueError("field 'mass' must be finite and positive for every vertex")
    if npatch < 1:
        raise ValueError("field 'patch_centres' must name at least one patch")
    pv = out["patch_of_vertex"]
    if pv.min() < 0 or pv.max() >= npatch:
        raise ValueError(f"field 'patch_of_vertex' holds patch ids outside [0, {npatch})")
    if not np.isin(out["layer"], (0, 1, 2)).all():
        raise ValueError("field 'layer' must only hold 0, 1 or 2")
    return out


def mesh_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (unique sorted undirected edges, number of faces using each edge)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges.reshape(-1, 2).astype(np.int64), counts


def lumped_mass(vertices: np.ndarray, faces: np.ndarray, areal_density_kg_m2: float) -> np.ndarray:
    """Return per-vertex mass with a third of each triangle's mass at every corner."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    m = np.zeros(v.shape[0])
    np.add.at(m, f.ravel(), np.repeat(area * areal_density_kg_m2 / 3.0, 3))
    return m


def make_template(name: str, kind: str, vertices, faces, density_kg_m3: float, thickness_m: float,
                  n_patches: int, seed: int, layer=None, report=()) -> Template:
    """Derive edges, boundary, lumped mass and patches from a rest mesh and build a Template."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or f.size == 0:
        raise ValueError(f"make_template '{name}': need (V,3) vertices and non-empty (F,3) faces")
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(f"make_template '{name}': face indices outside [0, {v.shape[0]})")
    if not (density_kg_m3 > 0 and thickness_m > 0):
        raise ValueError(f"make_template '{name}': density_kg_m3 and thickness_m must be > 0")
    edges, counts = mesh_edges(f)
    boundary = np.unique(edges[counts == 1])
    mass = lumped_mass(v, f, density_kg_m3 * thickness_m)
    if not (mass > 0).all():
        # A massless vertex would give the simulator an infinite inverse mass.
        bad = int((mass <= 0).sum())
        raise ValueError(f"make_template '{name}': {bad} vertices touch no triangle of positive area")
    centres, assignment = patch_partition(v, edges, n_patches, seed)
    if layer is None:
        layer = np.zeros(v.shape[0], dtype=np.int8)
    return Template(name=name, kind=kind, vertices=v, faces=f, edges=edges,
                    boundary=boundary.astype(np.int64), mass=mass, patch_centres=centres,
                    patch_of_vertex=assignment, layer=layer, report=tuple(report))


def save_template(t: Template, path) -> None:
    """Write the template to one deterministic .npz file, atomically."""
    members = {"name": np.array(t.name), "kind": np.array(t.kind),
               "report": np.array(list(t.report), dtype=str).reshape(-1)}
    members.update({key: getattr(t, key) for key in _ARRAYS})
    write_npz(path, members)


def load_template(path) -> Template:
    """Read and validate a template written by save_template."""
    path = os.fspath(path)
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("it holds a bare array, not an .npz archive")
        with z:
            d = {key: z[key] for key in z.files}
    except FileNotFoundError:
        raise ValueError(f"template file {path} does not exist") from None
    except Exception as exc:  # zip, header and decompression errors all mean a malformed file
        msg = (str(exc).splitlines() or [""])[0]
        raise ValueError(f"template file {path} is not a readable .npz: "
                         f"{type(exc).__name__}: {msg}") from None
    want = {"name", "kind", "report", *_ARRAYS}
    missing = sorted(want - set(d))
    if missing:
        raise ValueError(f"template file {path}: missing field '{missing[0]}'")
    for key in ("name", "kind"):
        if d[key].dtype.kind != "U" or d[key].ndim != 0:
            raise ValueError(f"template file {path}: field '{key}' is not a unicode scalar")
        d[key] = str(d[key])
    rep = d["report"]
    if rep.dtype.kind != "U" or rep.ndim != 1:
        # An empty string array saved by save_template has dtype '<U1', so only kind matters.
        raise ValueError(f"template file {path}: field 'report' is not a 1-D unicode array")
    d["report"] = tuple(str(s) for s in rep)
    try:
        return Template(**{k: d[k] for k in want})
    except ValueError as exc:
        raise ValueError(f"template file {path}: {exc}") from None
