"""docs/deploy.md's flow on one machine: the bundle as a DVC output, pushed to the project's default remote
(.dvc/config as shipped), a second clone pulls it (`dvc pull deploy`) at the commit that holds its dvc.lock
and answers a plan request from it; the commit `dvc repro deploy` ran on cannot."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
from helpers import ROOT, run

from uniclothdiff.data.npz import write_npz

GIT = ["git", "-c", "user.name=test", "-c", "user.email=test@example.com"]


def test_a_clone_pulls_the_bundle_from_the_default_remote_and_plans(bundle_dir, study, tmp_path):
    project = tmp_path / "project"
    project.mkdir()
    run(["git", "init", "-q"], project)
    run(["dvc", "init", "-q"], project)
    shutil.copyfile(ROOT / ".dvc" / "config", project / ".dvc" / "config")  # the default remote as shipped
    # A deploy stage whose output is the tiny bundle (the real stage builds and checks it; here it is copied).
    copy = f"import shutil; shutil.copytree({str(bundle_dir)!r}, 'models/bundle')"
    run(["dvc", "stage", "add", "-q", "-n", "deploy", "-o", "models/bundle", f'python -c "{copy}"'], project)
    run(["git", "add", "-A"], project)
    run([*GIT, "commit", "-qm", "deploy stage"], project)
    run(["dvc", "repro", "deploy"], project)
    run(["git", "add", "-A"], project)  # dvc.lock and models/.gitignore
    run([*GIT, "commit", "-qm", "deploy: bundle"], project)  # the commit that holds the bundle's dvc.lock
    run(["dvc", "push", "deploy"], project)
    # The relative URL resolves against .dvc/: a folder next to the project, shared by clones next to it.
    assert (tmp_path / "uniclothdiff-dvc-remote").is_dir()

    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(project), str(clone)], tmp_path)
    env = dict(os.environ, PATH=f"{os.path.dirname(sys.executable)}:{os.environ['PATH']}")
    run(["git", "checkout", "-q", "HEAD~1"], clone)  # where `dvc repro deploy` ran: no lock entry yet
    early = subprocess.run(["dvc", "pull", "deploy"], cwd=clone, env=env, capture_output=True, text=True)
    assert early.returncode != 0 and not (clone / "models" / "bundle" / "manifest.json").exists()
    run(["git", "checkout", "-q", "-"], clone)
    run(["dvc", "pull", "deploy"], clone)
    assert json.loads((clone / "models" / "bundle" / "manifest.json").read_text()) == json.loads(
        (bundle_dir / "manifest.json").read_text())

    write_npz(clone / "capture.npz", {"points": study.cloud})
    write_npz(clone / "goal.npz", {"mesh": study.goal})
    r = subprocess.run([sys.executable, "-m", "uniclothdiff.cli", "plan-once", "capture.npz", "--goal", "goal.npz",
                        "--garment", "cloth", "--threads", "1", "--out", "plan.json"],  # --bundle models/bundle
                       cwd=clone, env=dict(env, PYTHONPATH=str(ROOT)), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and "plan-once cloth: grasp vertex" in r.stderr, r.stderr[-3000:]
    plan = json.loads((clone / "plan.json").read_text())
    assert plan["bundle_id"] == json.loads((bundle_dir / "manifest.json").read_text())["bundle_id"]
    assert np.asarray(plan["waypoints"]).shape == (study.params.plan.horizon, 3)
