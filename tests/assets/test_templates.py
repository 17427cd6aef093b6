"""Procedural templates, Template invariants and deterministic .npz round trips."""
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from uniclothdiff.assets import Template, build_template, load_template, make_template, save_template
from uniclothdiff.assets.garments import longsleeve, square_cloth, tshirt

SHIRT = dict(resolution=13, body_width_m=0.5, body_length_m=0.7, sleeve_length_m=0.2,
             sleeve_width_m=0.18, neck_width_m=0.18, layer_gap_m=0.01)
LONG = dict(SHIRT, sleeve_length_m=0.6, sleeve_width_m=0.13)


def _edge_counts(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)


def _n_components(n, edges):
    g = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1]


def _boundary_loops(n, faces):
    edges, counts = _edge_counts(faces)
    b = edges[counts == 1]
    # Each boundary vertex must sit on exactly two boundary edges for the loops to be simple.
    assert (np.bincount(b.ravel(), minlength=n)[np.unique(b)] == 2).all()
    return len(np.unique(_n_components(n, b)[np.unique(b)]))


def test_square_counts_mass_and_placement():
    v, f = square_cloth(25, 0.4)
    assert v.shape == (625, 3) and f.shape == (1152, 3)
    t = make_template("sq", "square", v, f, density_kg_m3=300.0, thickness_m=5e-4, n_patches=8, seed=0)
    assert t.mass.dtype == np.float32 and t.mass.sum() == pytest.approx(300.0 * 5e-4 * 0.4 ** 2, rel=1e-5)
    assert np.all(t.vertices[:, 2] == 0.0)
    lo, hi = t.vertices.min(0), t.vertices.max(0)
    assert np.allclose((lo + hi)[:2], 0.0, atol=1e-7) and np.allclose(hi[:2] - lo[:2], 0.4)
    assert t.edges.shape == (2 * 25 * 24 + 24 * 24, 2)  # grid edges + one diagonal per cell
    assert (t.edges[:, 0] < t.edges[:, 1]).all()
    assert (np.lexsort(t.edges.T[::-1]) == np.arange(len(t.edges))).all()
    assert t.boundary.size == 4 * 24 and (np.diff(t.boundary) > 0).all()
    assert t.n_vertices == 625 and t.n_patches == 8 and (t.layer == 0).all()
    assert _boundary_loops(625, t.faces) == 1
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert (normals[:, 2] > 0).all()


def test_tshirt_topology_layers_and_seams():
    v, f, layer = tshirt(**SHIRT)
    n = len(v)
    edges, counts = _edge_counts(f)
    assert counts.max() == 2  # manifold: no edge on three faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)  # consistently oriented
    assert len(np.unique(_n_components(n, edges))) == 1
    assert _boundary_loops(n, f) == 4
    gap = SHIRT["layer_gap_m"]
    assert np.allclose(v[layer == 0, 2], 0.0) and np.allclose(v[layer == 1, 2], gap)
    assert np.allclose(v[layer == 2, 2], gap / 2)
    assert v[:, 2].min() == 0.0
    lo, hi = v.min(0), v.max(0)
    assert np.allclose((lo + hi)[:2], 0.0, atol=1e-6)
    # Seam vertices are used by both panels' triangles: shared, not duplicated.
    seam = np.nonzero(layer == 2)[0]
    assert seam.size > 0
    corner_layers = layer[f]
    back = (corner_layers == 0).any(1)
    front = (corner_layers == 1).any(1)
    used_back = np.isin(seam, f[back]); used_front = np.isin(seam, f[front])
    assert used_back.all() and used_front.all()
    assert not ((corner_layers == 0).any(1) & (corner_layers == 1).any(1)).any()
    # Same outline: the panels' own vertices coincide in xy.
    xy = lambda m: np.unique(np.round(v[m, :2], 6), axis=0)
    assert np.array_equal(xy(layer == 0), xy(layer == 1))


def test_longsleeve_spans_wider_than_tshirt():
    vt, _, _ = tshirt(**SHIRT)
    vl, fl, ll = longsleeve(**LONG)
    assert np.ptp(vl[:, 0]) > np.ptp(vt[:, 0]) + 0.5
    assert _boundary_loops(len(vl), fl) == 4 and set(np.unique(ll)) == {0, 1, 2}


def test_bad_shirt_dimensions_raise():
    with pytest.raises(ValueError, match="sleeve_width_m"):
        tshirt(**dict(SHIRT, sleeve_width_m=0.01))


def test_build_template_shirt_and_square():
    t = build_template("shirt", SimpleNamespace(kind="tshirt", **SHIRT), n_patches=12,
                       density_kg_m3=250.0, thickness_m=4e-4, seed=3)
    assert t.kind == "tshirt" and t.n_patches == 12 and t.report
    assert set(np.unique(t.layer)) == {0, 1, 2}
    sq = build_template("sq", SimpleNamespace(kind="square", resolution=5, side_m=1.0), 2, 100.0, 1e-3, 0)
    assert sq.n_vertices == 25
    with pytest.raises(ValueError, match="unknown kind"):
        build_template("x", SimpleNamespace(kind="cube"), 2, 1.0, 1.0, 0)


def _template():
    return build_template("shirt", SimpleNamespace(kind="tshirt", **SHIRT), 6, 250.0, 4e-4, seed=1)


def test_save_load_round_trip_and_byte_identical(tmp_path):
    t = _template()
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    save_template(t, a)
    save_template(_template(), str(b))
    assert a.read_bytes() == b.read_bytes()
    assert not (tmp_path / "a.npz.tmp").exists()
    u = load_template(a)
    assert u == t and u.report == t.report and isinstance(u.report, tuple)
    for key in ("vertices", "faces", "edges", "boundary", "mass", "patch_centres", "patch_of_vertex", "layer"):
        assert getattr(u, key).dtype == getattr(t, key).dtype
    with np.load(a, allow_pickle=False) as z:
        assert str(z["name"]) == "shirt"
    with pytest.raises(ValueError):
        u.vertices[0, 0] = 1.0  # arrays are read-only like the frozen dataclass


def test_empty_report_round_trip(tmp_path):
    v, f = square_cloth(4, 1.0)
    t = make_template("s", "square", v, f, 100.0, 1e-3, 3, 0)
    save_template(t, tmp_path / "s.npz")
    assert load_template(tmp_path / "s.npz").report == ()


def test_load_malformed_files_raise(tmp_path):
    save_template(_template(), tmp_path / "good.npz")
    data = (tmp_path / "good.npz").read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a zip at all" * 10)
    for bad in ("trunc.npz", "junk.npz", "missing.npz"):
        with pytest.raises(ValueError, match=bad):
            load_template(tmp_path / bad)
    good = dict(np.load(tmp_path / "good.npz"))
    broken = dict(good, faces=good["faces"] + 10_000)
    np.savez(tmp_path / "range.npz", **broken)
    with pytest.raises(ValueError, match="'faces'"):
        load_template(tmp_path / "range.npz")
    np.savez(tmp_path / "short.npz", **dict(good, mass=good["mass"][:-1]))
    with pytest.raises(ValueError, match="'mass'"):
        load_template(tmp_path / "short.npz")
    np.savez(tmp_path / "nofield.npz", **{k: x for k, x in good.items() if k != "layer"})
    with pytest.raises(ValueError, match="'layer'"):
        load_template(tmp_path / "nofield.npz")


def test_template_equality_detects_difference():
    t = _template()
    fields = {k: getattr(t, k) for k in t.__dataclass_fields__}
    other = Template(**dict(fields, mass=t.mass * 2))
    assert other != t and Template(**fields) == t
