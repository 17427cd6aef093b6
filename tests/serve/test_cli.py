"""The verbs: `deploy` builds and checks a bundle in a fresh process, `plan-once` plans for capture files,
`serve` refuses to start where it must."""
import json

import numpy as np
import pytest
import yaml
from serve_helpers import tiny_deploy_params_dict

from uniclothdiff.cli import main
from uniclothdiff.data.npz import write_npz
from uniclothdiff.serve.bundle import load_bundle
from uniclothdiff.serve.engine import Engine
from uniclothdiff.serve.stage import self_check

GANTRY = """<?xml version="1.0"?>
<robot name="gantry">
  <link name="base"/>
  {links}
  <joint name="jx" type="prismatic"><parent link="base"/><child link="x"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="jy" type="prismatic"><parent link="x"/><child link="y"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="jz" type="prismatic"><parent link="y"/><child link="tool"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""
LINK = ('<link name="{}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" '
        'iyz="0"/></inertial></link>')


@pytest.fixture(scope="module")
def deployed(study, tmp_path_factory):
    root = tmp_path_factory.mktemp("deploy")
    (root / "params.yaml").write_text(yaml.safe_dump(tiny_deploy_params_dict()))
    rc = main(["deploy", "--params", str(root / "params.yaml"), "--models", str(study.models), "--assets",
               str(study.assets), "--fuse", str(study.fuse), "--out", str(root / "bundle"), "--metrics",
               str(root / "deploy.json"), "--provenance", str(root / "bundle.json"),
               "--timing", str(root / "timing.json")])
    assert rc == 0
    return root


def test_deploy_builds_the_bundle_and_a_fresh_process_reproduces_its_plan(deployed, capsys):
    m = json.loads((deployed / "deploy.json").read_text())
    manifest = json.loads((deployed / "bundle" / "manifest.json").read_text())
    assert m["check_passed"] and m["garments"]["cloth"]["max_waypoint_difference_m"] <= 1e-6
    assert m["files"] == len(manifest["files"])
    # The metrics are content (a rerun anywhere writes the same file); the wall times go to the timing file.
    assert set(m) == {"files", "bytes", "check_passed", "garments"}  # numbers only: the ids are apart
    ids = json.loads((deployed / "bundle.json").read_text())
    assert ids == {k: manifest[k] for k in ("bundle_id", "code_sha256", "params_sha256")}
    assert set(m["garments"]["cloth"]) == {"grasp_vertex", "max_waypoint_difference_m"}
    t = json.loads((deployed / "timing.json").read_text())
    assert t["verb"] == "deploy" and t["wall_s"] > 0
    assert set(t["garments"]["cloth"]) == {"plan_s", "estimate_s", "fresh_process_s"}
    assert not (deployed / "bundle.partial").exists()
    assert {"check/cloth-observation.npz", "check/cloth-goal.npz", "check/cloth-plan.json"} <= set(
        json.loads((deployed / "bundle" / "manifest.json").read_text())["files"])
    engine = Engine(load_bundle(deployed / "bundle"))
    assert self_check(engine, atol=1e-6)["cloth"] <= 1e-6


def test_plan_once_plans_for_capture_files_locally_and_through_the_service(deployed, study, url, tmp_path, capsys):
    write_npz(tmp_path / "capture.npz", {"points": study.cloud})
    write_npz(tmp_path / "goal.npz", {"mesh": study.goal})
    args = [str(tmp_path / "capture.npz"), "--goal", str(tmp_path / "goal.npz"), "--garment", "cloth"]
    assert main(["plan-once", *args, "--bundle", str(deployed / "bundle"), "--out", str(tmp_path / "a.json")]) == 0
    assert "plan-once cloth: grasp vertex" in capsys.readouterr().err
    assert main(["plan-once", *args, "--url", url, "--out", str(tmp_path / "b.json")]) == 0
    capsys.readouterr()
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    assert a["grasp"] == b["grasp"] and a["waypoints"] == b["waypoints"] and a["cost"] == b["cost"]
    # A refusal is one line naming the reason.
    write_npz(tmp_path / "far.npz", {"points": study.cloud + 5.0})
    assert main(["plan-once", str(tmp_path / "far.npz"), "--goal", str(tmp_path / "goal.npz"), "--garment", "cloth",
                 "--url", url]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "refused with 422" in err and "workspace" in err and "\n" not in err


def test_plan_once_turns_waypoints_into_joint_positions_with_a_urdf(deployed, study, tmp_path):
    (tmp_path / "gantry.urdf").write_text(GANTRY.format(links="".join(LINK.format(n) for n in ("x", "y", "tool"))))
    write_npz(tmp_path / "now.npz", {"mesh": study.now})
    write_npz(tmp_path / "goal.npz", {"mesh": study.goal})
    assert main(["plan-once", str(tmp_path / "now.npz"), "--goal", str(tmp_path / "goal.npz"), "--garment", "cloth",
                 "--bundle", str(deployed / "bundle"), "--urdf", str(tmp_path / "gantry.urdf"), "--ee-link", "tool",
                 "--out", str(tmp_path / "p.json")]) == 0
    r = json.loads((tmp_path / "p.json").read_text())
    q = np.asarray(r["joint_trajectory"]["qpos"])
    assert r["joint_trajectory"]["joints"] == ["jx", "jy", "jz"]
    np.testing.assert_allclose(q, [r["grasp"]["position"], *r["waypoints"]], atol=1e-3)  # prismatic x, y, z


@pytest.mark.parametrize("args, env, match", [
    (["--host", "0.0.0.0"], {}, "is not a loopback address: set UNICLOTHDIFF_TOKEN or --token-file"),
    (["--host", "192.168.1.20"], {"UNICLOTHDIFF_TOKEN": "short"}, "at least 16 printable characters"),
    (["--host", "10.0.0.2", "--token-file", "/nonexistent/token"], {},
     "--token-file /nonexistent/token: file not found"),
])
def test_serve_refuses_to_start_beyond_loopback_without_a_usable_token(args, env, match, monkeypatch, capsys):
    monkeypatch.delenv("UNICLOTHDIFF_TOKEN", raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert main(["serve", "--bundle", "/nonexistent/bundle", *args]) == 2  # refused before the bundle is read
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err


def test_the_token_rules():
    from uniclothdiff.serve.server import is_loopback, resolve_token

    assert all(is_loopback(h) for h in ("127.0.0.1", "::1", "localhost", "127.0.0.5", "[::1]"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "::", "192.168.0.3", "robot.local"))
    assert resolve_token("127.0.0.1", environ={}) is None
    assert resolve_token("0.0.0.0", environ={"UNICLOTHDIFF_TOKEN": "x" * 20}) == "x" * 20


def test_a_truncated_weights_file_under_a_consistent_manifest_is_one_line_and_exit_2(bundle_dir, study, tmp_path,
                                                                                      capsys, monkeypatch):
    """The manifest was rebuilt over the damaged file, so only the model's own hash check (CheckpointError)
    catches it: serve and plan-once refuse in one line, before anything is served."""
    import shutil

    from uniclothdiff.serve.bundle import write_manifest

    monkeypatch.delenv("UNICLOTHDIFF_TRACEBACK", raising=False)
    b = tmp_path / "bundle"
    shutil.copytree(bundle_dir, b)
    weights = b / "cloth" / "dpm" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    m = json.loads((b / "manifest.json").read_text())
    write_manifest(b, {k: m[k] for k in ("garments", "sources", "code_sha256")})
    write_npz(tmp_path / "capture.npz", {"points": study.cloud})
    write_npz(tmp_path / "goal.npz", {"mesh": study.goal})
    for argv in (["serve", "--bundle", str(b), "--port", "0"],
                 ["plan-once", str(tmp_path / "capture.npz"), "--goal", str(tmp_path / "goal.npz"), "--garment",
                  "cloth", "--bundle", str(b)]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err
        assert "cloth/dpm/model.safetensors does not match" in err and "truncated" in err
