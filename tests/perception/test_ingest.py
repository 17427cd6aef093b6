"""Ingest of real captures: checked, downsampled like simulated observations, or refused in one line."""
import numpy as np
import open3d as o3d
import pytest
from helpers import default_params_dict

from uniclothdiff.cli import main
from uniclothdiff.data import read_observations


def _cloud(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-0.15, 0.15, (n, 2)), rng.uniform(0.0, 0.02, n)]


def test_ply_pcd_and_npz_captures_become_observations_without_ground_truth(tmp_path, capsys):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_cloud()))
    o3d.io.write_point_cloud(str(tmp_path / "a.ply"), pc)
    o3d.io.write_point_cloud(str(tmp_path / "b.pcd"), pc)
    np.savez(tmp_path / "c.npz", points=_cloud(seed=1))
    out = tmp_path / "captures"
    rc = main(["ingest", str(tmp_path / "a.ply"), str(tmp_path / "b.pcd"), str(tmp_path / "c.npz"),
               "--garment", "cloth", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    obs = list(read_observations(out / "cloth"))
    assert len(obs) == 3
    n = default_params_dict()["fuse"]["points"]
    for o in obs:
        assert o.points.shape == (n, 3) and o.positions is None and o.occlusion == "real"


@pytest.mark.parametrize("case,expect", [
    ("nan", "NaN or infinite"),
    ("empty", "no points"),
    ("outside", "outside the workspace box"),
    ("shape", "shape (N, 3)"),
    ("suffix", "unsupported extension"),
    ("missing", "file not found"),
])
def test_a_bad_capture_is_a_one_line_error_and_nothing_is_written(tmp_path, capsys, case, expect):
    good = tmp_path / "good.npz"
    np.savez(good, points=_cloud())
    bad = tmp_path / "bad.npz"
    pts = _cloud()
    if case == "nan":
        pts[10, 1] = np.nan
    elif case == "empty":
        pts = np.zeros((0, 3))
    elif case == "outside":
        pts[0] = [2.0, 0.0, 0.0]
    elif case == "shape":
        pts = pts[:, :2]
    if case == "suffix":
        bad = tmp_path / "bad.xyz"
        bad.write_text("0 0 0\n")
    elif case != "missing":
        np.savez(bad, points=pts)
    out = tmp_path / "captures"
    rc = main(["ingest", str(good), str(bad), "--garment", "cloth", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and expect in err and err.count("\n") == 1
    assert not out.exists()
