"""The bundle: every file hashed in the manifest, and a bundle that does not match it refuses to load."""
import json
import shutil
import subprocess

import numpy as np
import pytest
from serve_helpers import _save, tiny_params

from uniclothdiff.cli import main
from uniclothdiff.data.datasets import DynamicsStats
from uniclothdiff.train.checkpoint import code_fingerprint
from uniclothdiff.serve.bundle import BundleError, build_bundle, load_bundle, verify_bundle, write_manifest
from uniclothdiff.serve.engine import Engine


def test_the_manifest_lists_every_file_with_its_hash_and_the_code_and_params_hashes(bundle_dir, study):
    m = json.loads((bundle_dir / "manifest.json").read_text())
    files = sorted(p.relative_to(bundle_dir).as_posix() for p in bundle_dir.rglob("*") if p.is_file())
    assert sorted(m["files"]) == [f for f in files if f != "manifest.json"]
    need = {"cloth/dpm/model.safetensors", "cloth/ddm/model.json", "cloth/template.npz", "params.json"}
    assert need <= set(m["files"])
    assert all(len(v["sha256"]) == 64 and v["bytes"] > 0 for v in m["files"].values())
    assert m["code_sha256"] == code_fingerprint() and len(m["params_sha256"]) == 64 and m["garments"] == ["cloth"]
    assert "commit" not in m and "dirty" not in m
    params = json.loads((bundle_dir / "params.json").read_text())
    assert set(params) == {"seed", "garments", "simulate", "fuse", "dpm", "plan", "ddm", "deploy"}
    assert params["plan"]["samples"] == study.params.plan.samples
    b = load_bundle(bundle_dir)
    assert b.bundle_id == m["bundle_id"] and b.plan == study.params.plan and b.deploy == study.params.deploy
    assert b.garments["cloth"].n_vertices == 64 and b.garments["cloth"].embodiment == "gripper"


def test_the_same_inputs_give_the_same_bundle(bundle_dir, study, tmp_path):
    again = build_bundle(study.params, study.models, study.assets, tmp_path / "b")
    assert again["bundle_id"] == json.loads((bundle_dir / "manifest.json").read_text())["bundle_id"]


def test_a_bundle_built_on_another_commit_is_byte_identical(study, tmp_path, monkeypatch):
    """The manifest names the code by content, not the commit: a rebuild on a new commit changes no byte."""
    repo = tmp_path / "checkout"
    repo.mkdir()
    monkeypatch.chdir(repo)

    def git(*args):
        subprocess.run(["git", "-c", "user.name=test", "-c", "user.email=test@example.com", *args], check=True,
                       capture_output=True)

    git("init", "-q")
    builds = []
    for n in range(2):
        (repo / "notes.txt").write_text(f"commit {n}\n")
        git("add", "notes.txt")
        git("commit", "-qm", f"commit {n}")
        out = tmp_path / f"bundle-{n}"
        build_bundle(study.params, study.models, study.assets, out)
        builds.append({f.relative_to(out).as_posix(): f.read_bytes() for f in sorted(out.rglob("*")) if f.is_file()})
    assert "manifest.json" in builds[0] and builds[0] == builds[1]


def _copy(bundle_dir, tmp_path):
    out = tmp_path / "bundle"
    shutil.copytree(bundle_dir, out)
    return out


def test_a_changed_byte_in_the_weights_refuses_to_load_naming_the_file(bundle_dir, tmp_path, capsys):
    b = _copy(bundle_dir, tmp_path)
    f = b / "cloth" / "ddm" / "model.safetensors"
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0x01
    f.write_bytes(bytes(data))
    with pytest.raises(BundleError, match=r"cloth/ddm/model.safetensors: sha256 does not match the manifest"):
        load_bundle(b)
    # The service refuses to start on it, with one line.
    assert main(["serve", "--bundle", str(b), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "model.safetensors: sha256 does not match" in err and "\n" not in err


@pytest.mark.parametrize("change, match", [
    (lambda b: (b / "cloth" / "template.npz").unlink(), "template.npz: listed in the manifest but missing"),
    (lambda b: (b / "cloth" / "dpm" / "extra.safetensors").write_bytes(b"x"), "extra.safetensors: not in the manifest"),
    (lambda b: (b / "params.json").write_text((b / "params.json").read_text().replace('"seed": 0', '"seed": 1')),
     "params.json: sha256 does not match"),
    (lambda b: (b / "manifest.json").unlink(), "no manifest.json"),
    (lambda b: (b / "manifest.json").write_text("{"), "manifest.json: not valid JSON"),
    (lambda b: _edit_manifest(b, lambda m: m["files"].update({"../outside": m["files"]["params.json"]})),
     "is not a plain relative path"),
    (lambda b: _edit_manifest(b, lambda m: m.update(bundle_id="0" * 16)), "bundle_id does not match"),
    (lambda b: (b / "link").symlink_to(b / "params.json"), "link is a link"),
], ids=["missing", "extra", "params", "no-manifest", "bad-manifest", "traversal", "bundle-id", "symlink"])
def test_a_bundle_that_does_not_match_its_manifest_refuses_to_load(bundle_dir, tmp_path, change, match):
    b = _copy(bundle_dir, tmp_path)
    change(b)
    with pytest.raises(BundleError, match=match) as err:
        verify_bundle(b)
    assert "\n" not in str(err.value)


def _edit_manifest(b, fn):
    m = json.loads((b / "manifest.json").read_text())
    fn(m)
    (b / "manifest.json").write_text(json.dumps(m))


def test_a_consistent_manifest_over_wrong_models_is_refused(bundle_dir, tmp_path):
    b = _copy(bundle_dir, tmp_path)
    shutil.copyfile(b / "cloth" / "ddm" / "model.json", b / "cloth" / "dpm" / "model.json")
    shutil.copyfile(b / "cloth" / "ddm" / "model.safetensors", b / "cloth" / "dpm" / "model.safetensors")
    m = json.loads((b / "manifest.json").read_text())
    write_manifest(b, {k: m[k] for k in ("garments", "sources", "code_sha256")})
    with pytest.raises(BundleError, match="a ddm diffusion model, expected the dpm diffusion model"):
        load_bundle(b)


def test_building_with_missing_models_names_the_stage_to_run(study, tmp_path):
    with pytest.raises(BundleError, match=r"nothing/dpm/cloth-diffusion/model.json: missing \(run `dvc repro`"):
        build_bundle(study.params, tmp_path / "nothing", study.assets, tmp_path / "b")


def test_a_hand_trained_ddm_plans_for_a_hand_and_holds_the_patch_within_its_radius(study, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(study.models / "dpm", models / "dpm")
    params = tiny_params()
    _save("ddm", params, study.template, DynamicsStats(np.zeros(3), np.full(3, 0.005), np.full(3, 0.02), 0.05),
          models / "ddm" / "cloth-diffusion", hand=0.03)
    build_bundle(params, models, study.assets, tmp_path / "b")
    engine = Engine(load_bundle(tmp_path / "b"))
    assert engine.health()["garments"]["cloth"]["embodiment"] == "hand"
    req = {"garment": "cloth", "observation": {"mesh": study.now}, "goal": {"mesh": study.goal}, "embodiment": "hand"}
    r = engine.plan(engine.plan_request(req))
    near = np.flatnonzero(np.linalg.norm(study.now - study.now[r.grasp.vertex], axis=1) <= 0.03)
    assert r.embodiment == "hand" and r.grasp.vertices == near.tolist() and len(near) > 1
    unnamed = engine.plan(engine.plan_request({k: v for k, v in req.items() if k != "embodiment"}))
    assert unnamed.embodiment == "hand" and unnamed.grasp.vertex == r.grasp.vertex  # default: what it was trained for
    from uniclothdiff.serve.schema import RequestError

    with pytest.raises(RequestError, match="'gripper' is not what the bundle's cloth DDM was trained for"):
        engine.plan_request({**req, "embodiment": "gripper"})
