"""The serving path runs on the base install: it imports no training, simulation, evaluation, Prefect or DVC
module and none of the study extra's packages, and still answers plan requests when those are missing."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from uniclothdiff.data.npz import write_npz

ROOT = Path(__file__).resolve().parents[2]

# Never loaded by the serving modules, `uniclothdiff serve` or `uniclothdiff plan-once`.
FORBIDDEN = ["uniclothdiff.train.loop", "uniclothdiff.train.fitting", "uniclothdiff.sim", "uniclothdiff.evaluation",
             "uniclothdiff.baselines.analytical", "uniclothdiff.flows", "uniclothdiff.planning.trials",
             "uniclothdiff.planning.stage", "uniclothdiff.perception.raycast", "prefect", "prefect_dask", "dask",
             "distributed", "dvc", "dvclive", "sapien", "open3d", "trimesh", "numba", "matplotlib", "pandas",
             "pyvista", "pyacvd"]
# The study and fetch extras (pyproject.toml): absent from a base install. open3d is a base dependency (voxel grid
# and ICP of the serving path, PLY / PCD captures), imported only when a cloud is voxelised or aligned.
STUDY_PACKAGES = ["sapien", "prefect", "prefect_dask", "dask", "distributed", "trimesh", "numba", "matplotlib",
                  "pandas", "dvclive", "pyvista", "pyacvd", "tqdm", "rich", "dvc", "dvc_data", "scmrepo"]

LOADED = """
import sys
def loaded(names):
    # A name and its submodules; a package's light __init__ and its params section (pkg.config, which every
    # params validation loads) do not count.
    def hit(m, n):
        return m == n or m.startswith(n + ".")
    return sorted({n for n in names for m in list(sys.modules)
                   if hit(m, n) and not (m.endswith(".config") or (m == n and hasattr(sys.modules[m], "__path__")))})
"""
BLOCK = """
import sys
class _StudyExtraMissing:
    # A base install: every package of the study extra is missing.
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}} (blocked: study extra)", name=name)
        return None
sys.meta_path.insert(0, _StudyExtraMissing())
"""


def python(code: str, timeout: int = 900) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter on this worktree's package."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    env.pop("UNICLOTHDIFF_TRACEBACK", None)
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_serving_modules_and_a_mesh_plan_load_nothing_of_the_study(bundle_dir, study):
    code = LOADED + f"""
import uniclothdiff.serve.app, uniclothdiff.serve.server, uniclothdiff.serve.engine, uniclothdiff.serve.stage
from uniclothdiff.cli import build_parser
build_parser()
assert not loaded({FORBIDDEN!r}), loaded({FORBIDDEN!r})
import json
import numpy as np
from fastapi.testclient import TestClient
from uniclothdiff.serve.app import create_app
from uniclothdiff.serve.bundle import load_bundle
from uniclothdiff.serve.engine import Engine
engine = Engine(load_bundle({str(bundle_dir)!r}), threads=1)
now, goal = np.load({str(bundle_dir.parent / 'now.npy')!r}), np.load({str(bundle_dir.parent / 'goal.npy')!r})
with TestClient(create_app(engine)) as client:
    assert client.get("/healthz").json()["garments"]["cloth"]["vertices"] == len(now)
    r = client.post("/v1/plan", json={{"garment": "cloth", "observation": {{"mesh": now.tolist()}},
                                       "goal": {{"mesh": goal.tolist()}}}})
    assert r.status_code == 200, r.text
    print(json.dumps(r.json()["grasp"]))
print("loaded:", loaded({FORBIDDEN!r}))
"""
    np.save(bundle_dir.parent / "now.npy", study.now)
    np.save(bundle_dir.parent / "goal.npy", study.goal)
    r = python(code)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.strip().splitlines()
    assert lines[-1] == "loaded: []", lines[-1]
    assert 0 <= json.loads(lines[-2])["vertex"] < len(study.now)


def test_plan_once_and_the_verbs_help_work_without_the_study_extra(bundle_dir, study, tmp_path):
    write_npz(tmp_path / "capture.npz", {"points": study.cloud})
    write_npz(tmp_path / "goal.npz", {"mesh": study.goal})
    out = tmp_path / "plan.json"
    code = BLOCK.format(blocked=STUDY_PACKAGES) + LOADED + f"""
from uniclothdiff.cli import main
rc = main(["plan-once", {str(tmp_path / 'capture.npz')!r}, "--goal", {str(tmp_path / 'goal.npz')!r},
           "--garment", "cloth", "--bundle", {str(bundle_dir)!r}, "--threads", "1", "--out", {str(out)!r}])
assert rc == 0, rc
# The cloud was voxelised and aligned: open3d (a base dependency) is in; nothing else of the list.
print("loaded:", [n for n in loaded({FORBIDDEN!r}) if n != "open3d"], "open3d" in sys.modules)
"""
    r = python(code)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().splitlines()[-1] == "loaded: [] True"
    plan = json.loads(out.read_text())
    assert np.asarray(plan["waypoints"]).shape == (study.params.plan.horizon, 3)
    assert np.isfinite(plan["cost"]) and plan["alignment"] is not None

    for verb in ("serve", "plan-once"):
        r = python(BLOCK.format(blocked=STUDY_PACKAGES) + f"from uniclothdiff.cli import main; main([{verb!r}, '-h'])")
        assert r.returncode == 0 and "(default:" in r.stdout, r.stderr[-2000:]
    r = python(BLOCK.format(blocked=STUDY_PACKAGES) + "from uniclothdiff.cli import main; main(['--version'])")
    assert r.returncode == 0 and r.stdout.startswith("uniclothdiff "), r.stdout + r.stderr[-2000:]


def test_without_the_study_extra_study_features_fail_in_one_line(bundle_dir, study, tmp_path):
    write_npz(tmp_path / "goal.npz", {"mesh": study.goal})
    blocked = BLOCK.format(blocked=STUDY_PACKAGES) + "import sys; from uniclothdiff.cli import main; "
    cli = lambda args: python(blocked + f"sys.exit(main({args!r}))")  # noqa: E731
    urdf = cli(["plan-once", str(tmp_path / "goal.npz"), "--goal", str(tmp_path / "goal.npz"), "--garment", "cloth",
                "--bundle", str(bundle_dir), "--urdf", "robot.urdf", "--ee-link", "tool"])
    simulate = cli(["simulate", "--garment", "cloth"])
    for r, says in ((urdf, "--urdf: joint positions need SAPIEN"), (simulate, "no module named")):
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        line = r.stderr.strip().splitlines()[-1]
        assert line.startswith("error: ") and says in line and "study" in line, line
    # The robot host can still name its code hash (docs/deploy.md): provenance needs no study package.
    r = cli(["provenance"])
    assert r.returncode == 0 and len(r.stdout.strip()) == 12, r.stderr[-2000:]


def test_the_blocker_really_blocks_a_study_verb():
    """The block above is effective: a study verb that needs the simulator fails to import under it."""
    r = python(BLOCK.format(blocked=STUDY_PACKAGES) + "import uniclothdiff.sim.scene")
    assert r.returncode != 0 and "blocked: study extra" in r.stderr
