"""Imported worn 3-D T-shirt (quads, closed sleeves): remeshed to well-shaped triangles near the target."""
import numpy as np
import open3d as o3d
import pydantic
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components
from shirt_mesh import worn_tshirt_quads, write_worn_tshirt_obj

from uniclothdiff.assets import build_template, load_user_mesh
from uniclothdiff.config import MeshSpec

TARGET = 600


def _angles(v, f):
    """(F, 3) interior angles in degrees."""
    p = np.asarray(v, dtype=np.float64)[f]
    out = []
    for i in range(3):
        d1, d2 = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
        c = (d1 * d2).sum(1) / (np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1))
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return np.stack(out, 1)


def _aspect(v, f):
    """Circumradius / (2 inradius): 1 for an equilateral triangle, large for slivers."""
    p = np.asarray(v, dtype=np.float64)[f]
    a, b, c = (np.linalg.norm(p[:, (i + 1) % 3] - p[:, (i + 2) % 3], axis=1) for i in range(3))
    s = 0.5 * (a + b + c)
    area = np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 1e-300))
    return (a * b * c / (4 * area)) / (2 * area / s)


def _topology(v, f):
    """(edge face counts, boundary loops as lists of vertex ids, number of components)."""
    n = len(v)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    b = edges[counts == 1]
    g = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    on = np.unique(b)
    loops = [on[lab[on] == k] for k in np.unique(lab[on])]
    g2 = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return counts, loops, b, connected_components(g2, directed=False)[0]


def _self_intersections(v, f):
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(v, dtype=np.float64)),
                                     o3d.utility.Vector3iVector(np.asarray(f, dtype=np.int32)))
    return len(np.asarray(mesh.get_self_intersecting_triangles()))


def _segment_distance(p, a, b):
    """Distance from each point p to the polyline made of segments a[i]-b[i]."""
    ab = b - a
    t = np.clip(((p[:, None] - a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0, 1)
    return np.linalg.norm(a[None] + t[..., None] * ab[None] - p[:, None], axis=-1).min(1)


def _tri(q):
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


@pytest.fixture(scope="module")
def shirt_obj(tmp_path_factory):
    return write_worn_tshirt_obj(tmp_path_factory.mktemp("shirt") / "worn_tshirt.obj")


@pytest.fixture(scope="module")
def remeshed(shirt_obj):
    spec = MeshSpec(kind="mesh", path=str(shirt_obj), target_vertices=TARGET, scale=1.0, resample="remesh")
    return build_template("shirt", spec, n_patches=16, density_kg_m3=200.0, thickness_m=1e-3, seed=0)


def test_generated_shirt_is_a_welded_quad_tube_without_self_intersection(shirt_obj):
    v, q = worn_tshirt_quads()
    lines = shirt_obj.read_text().splitlines()
    assert sum(line.startswith("v ") for line in lines) == len(v) > 3000
    assert [len(line.split()) for line in lines if line.startswith("f ")] == [5] * len(q)
    f = _tri(q)
    counts, loops, _, n_comp = _topology(v, f)
    assert counts.max() == 2 and n_comp == 1          # manifold, sleeves welded to the torso
    assert len(loops) == 4                             # neck, waist, two cuffs
    assert len(v) - len(counts) + len(f) == 2 - 4      # a sphere with four holes
    assert trimesh.Trimesh(v, f, process=False).is_winding_consistent
    cuff_x = sorted(round(float(np.mean(v[l, 0])), 3) for l in loops)
    assert cuff_x[0] < -0.4 and cuff_x[-1] > 0.4       # the cuffs are the sleeve ends
    assert np.ptp(v[:, 1]) > 0.2                       # a 3-D tube, not a flat pattern
    assert _self_intersections(v, f) == 0
    # The check sees a crossing: push a band of the back panel through the front one.
    bad = v.copy()
    band = (bad[:, 1] < -0.05) & (np.abs(bad[:, 2] - 0.2) < 0.05)
    bad[band, 1] += 0.4
    assert _self_intersections(bad, f) > 0


def test_shirt_import_remeshes_to_well_shaped_triangles(shirt_obj, remeshed):
    t = remeshed
    v, f = t.vertices.astype(np.float64), t.faces
    assert abs(t.n_vertices - TARGET) <= 0.15 * TARGET
    assert any(line.startswith("remeshed (ACVD") for line in t.report)
    min_angle = _angles(v, f).min(1)
    assert np.mean(min_angle > 15.0) >= 0.99 and min_angle.min() > 10.0
    assert _aspect(v, f).max() < 3.0                    # no sliver anywhere
    counts, loops, b, n_comp = _topology(v, f)
    assert counts.max() == 2 and n_comp == 1 and len(loops) == 4
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
    assert mesh.is_vertex_manifold() and mesh.is_edge_manifold(allow_boundary_edges=True)
    assert trimesh.Trimesh(v, f, process=False).is_winding_consistent
    assert _self_intersections(v, f) == 0
    assert v[:, 2].min() == 0.0 and v[:, 2].max() > 0.5   # on the table, standing
    # The boundary stays where it was: both ways within a quarter of the mean edge.
    sv, sf, _ = load_user_mesh(shirt_obj)                   # the same file, placed, not resampled
    sv = sv.astype(np.float64)
    _, _, sb, _ = _topology(sv, sf)
    edge = np.linalg.norm(v[t.edges[:, 0]] - v[t.edges[:, 1]], axis=1).mean()
    assert _segment_distance(v[np.unique(b)], sv[sb[:, 0]], sv[sb[:, 1]]).max() < 0.25 * edge
    assert _segment_distance(sv[np.unique(sb)], v[b[:, 0]], v[b[:, 1]]).max() < 0.25 * edge
    # Mass is that of the shirt's area (so the surface kept its size).
    area = trimesh.Trimesh(sv, sf, process=False).area
    assert t.mass.sum() == pytest.approx(200.0 * 1e-3 * area, rel=0.03)


def test_decimation_of_the_same_shirt_leaves_slivers(shirt_obj, remeshed):
    # What the remesh replaces: quadric decimation to the same count gives far worse triangles.
    dv, df, report = load_user_mesh(shirt_obj, target_vertices=TARGET, resample="decimate")
    assert any("decimated" in line for line in report)
    dec = _angles(dv, df).min(1)
    new = _angles(remeshed.vertices, remeshed.faces).min(1)
    assert np.mean(dec > 15.0) < 0.9 and dec.min() < 5.0
    assert np.percentile(new, 1) > np.percentile(dec, 1) + 15.0


def test_remesh_refines_a_coarse_file(tmp_path):
    v, f = np.array([[0, 0, 0], [0.4, 0, 0], [0.4, 0.3, 0.05], [0, 0.3, 0.05]], float), np.array([[0, 1, 2, 3]])
    trimesh.Trimesh(v, _tri(f), process=False).export(tmp_path / "quad.obj")
    rv, rf, report = load_user_mesh(tmp_path / "quad.obj", target_vertices=150)
    assert abs(len(rv) - 150) <= 0.15 * 150 and len(rv) > 4
    assert _angles(rv, rf).min() > 15.0
    counts, loops, _, n_comp = _topology(rv, rf)
    assert counts.max() == 2 and len(loops) == 1 and n_comp == 1
    lo, hi = rv.min(0), rv.max(0)  # corners kept: same extent as the file
    assert np.allclose(hi - lo, [0.4, 0.3, 0.05], atol=1e-6)


def test_resample_is_validated(tmp_path):
    with pytest.raises(pydantic.ValidationError):
        MeshSpec(kind="mesh", path="x.obj", target_vertices=600, scale=1.0, resample="smooth")
    with pytest.raises(ValueError, match="resample"):  # no default: params.yaml says which
        MeshSpec(kind="mesh", path="x.obj", target_vertices=600, scale=1.0)
    v, f = worn_tshirt_quads(cell_m=0.05)
    trimesh.Trimesh(v, _tri(f), process=False).export(tmp_path / "s.obj")
    with pytest.raises(ValueError, match="s.obj.*resample"):
        load_user_mesh(tmp_path / "s.obj", target_vertices=100, resample="smooth")
