"""User mesh import: cleaning report, decimation, PLY, placement and error messages."""
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from uniclothdiff.assets import build_template
from uniclothdiff.assets.garments import square_cloth
from uniclothdiff.assets.mesh_import import load_user_mesh


def _quad_obj(path, n=6, offset=(5.0, -2.0, 1.0)):
    """Write an n x n vertex quad grid with every vertex duplicated once and a stray triangle."""
    lines = []
    xs = np.linspace(0.0, 0.5, n)
    for y in xs:
        for x in xs:
            lines.append(f"v {x + offset[0]} {y + offset[1]} {offset[2]}")
    dup = len(lines)
    for y in xs:
        for x in xs:
            lines.append(f"v {x + offset[0]} {y + offset[1]} {offset[2]}")
    stray = 2 * dup
    lines += [f"v {offset[0] + 3} {offset[1]} {offset[2]}", f"v {offset[0] + 4} {offset[1]} {offset[2]}",
              f"v {offset[0] + 3} {offset[1] + 1} {offset[2] + 1}"]
    for r in range(n - 1):
        for c in range(n - 1):
            a = r * n + c
            # Alternate between the original and the duplicated copy so welding is required.
            o = dup if (r + c) % 2 else 0
            lines.append(f"f {a + 1 + o} {a + 2} {a + n + 2 + o} {a + n + 1}")
    lines.append(f"f {stray + 1} {stray + 2} {stray + 3}")
    lines.append(f"f {1} {2} {n + 2}")   # duplicate of half the first quad
    path.write_text("\n".join(lines) + "\n")
    return n


def test_obj_quads_duplicates_and_stray_component(tmp_path):
    n = _quad_obj(tmp_path / "cloth.obj")
    v, f, report = load_user_mesh(tmp_path / "cloth.obj")
    text = "\n".join(report)
    assert v.shape == (n * n, 3) and v.dtype == np.float32
    assert f.shape == (2 * (n - 1) ** 2, 3)  # quads triangulated, duplicate face dropped
    assert "stray component" in text and "3 vertices" in text
    assert "merged" in text and "duplicate faces" in text
    lo, hi = v.min(0), v.max(0)
    assert np.allclose((lo + hi)[:2], 0.0, atol=1e-6) and lo[2] == 0.0
    assert np.allclose(hi - lo, [0.5, 0.5, 0.0], atol=1e-6)


def test_decimation_hits_target(tmp_path):
    v, f = square_cloth(41, 1.0)
    v = v.copy()
    v[:, 2] = 0.05 * np.sin(4 * v[:, 0]) * np.cos(3 * v[:, 1])  # 3-D so quadrics have work to do
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "big.obj")
    target = 400
    dv, df, report = load_user_mesh(tmp_path / "big.obj", target_vertices=target, resample="decimate")
    assert abs(len(dv) - target) <= 0.1 * target
    assert any("decimated" in line for line in report)
    assert df.max() < len(dv) and dv[:, 2].min() == 0.0


def test_ply_and_scale(tmp_path):
    v, f = square_cloth(5, 1.0)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "sq.ply")
    pv, pf, _ = load_user_mesh(tmp_path / "sq.ply", scale=0.5)
    assert pv.shape == (25, 3) and pf.shape == (32, 3)
    assert np.allclose(np.ptp(pv, axis=0), [0.5, 0.5, 0.0], atol=1e-6)
    header = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n")
    (tmp_path / "quad.ply").write_text(header + "0 0 0\n1 0 0\n1 1 0.2\n0 1 0.2\n4 0 1 2 3\n")
    qv, qf, _ = load_user_mesh(tmp_path / "quad.ply")
    assert qf.shape == (2, 3) and qv[:, 2].min() == 0.0


def test_build_template_from_mesh(tmp_path):
    _quad_obj(tmp_path / "cloth.obj")
    spec = SimpleNamespace(kind="mesh", path=str(tmp_path / "cloth.obj"), target_vertices=None, scale=1.0)
    t = build_template("user", spec, n_patches=4, density_kg_m3=200.0, thickness_m=1e-3, seed=0)
    assert t.kind == "mesh" and any("stray" in r for r in t.report)
    assert t.mass.sum() == pytest.approx(200.0 * 1e-3 * 0.25, rel=1e-5)


def test_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="nothere.obj"):
        load_user_mesh(tmp_path / "nothere.obj")
    (tmp_path / "m.stl").write_text("solid x\nendsolid x\n")
    with pytest.raises(ValueError, match="unsupported extension"):
        load_user_mesh(tmp_path / "m.stl")
    (tmp_path / "pts.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(ValueError, match="pts.obj.*no faces"):
        load_user_mesh(tmp_path / "pts.obj")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match="nan.obj.*non-finite"):
        load_user_mesh(tmp_path / "nan.obj")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match="flat.obj"):
        load_user_mesh(tmp_path / "flat.obj")
