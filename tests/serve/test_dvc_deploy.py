"""docs/deploy.md's flows on one machine: the bundle as a DVC output, pushed to the project's default remote
(.dvc/config as shipped). A second clone pulls it (`dvc pull deploy`) at the commit that holds its dvc.lock
and answers a plan request from it; the commit `dvc repro deploy` ran on cannot. And a robot host with no
clone fetches the tagged bundle, the artifact dvc.yaml declares, with `dvc artifacts get` into an empty
folder, and `uniclothdiff serve --bundle` answers /healthz from it."""
import json
import os
import shutil
import socket
import subprocess
import sys
import time

import httpx
import numpy as np
import yaml
from helpers import ROOT, run

from uniclothdiff.data.npz import write_npz

GIT = ["git", "-c", "user.name=test", "-c", "user.email=test@example.com"]


def deployed_project(tmp_path, bundle_dir, artifacts: bool = False):
    """A project whose deploy stage outputs the tiny bundle, run, committed and pushed to the default remote."""
    project = tmp_path / "project"
    project.mkdir()
    run(["git", "init", "-q"], project)
    run(["dvc", "init", "-q"], project)
    shutil.copyfile(ROOT / ".dvc" / "config", project / ".dvc" / "config")  # the default remote as shipped
    # A deploy stage whose output is the tiny bundle (the real stage builds and checks it; here it is copied).
    copy = f"import shutil; shutil.copytree({str(bundle_dir)!r}, 'models/bundle')"
    run(["dvc", "stage", "add", "-q", "-n", "deploy", "-o", "models/bundle", f'python -c "{copy}"'], project)
    if artifacts:  # the project's own artifacts entry
        entry = yaml.safe_load((ROOT / "dvc.yaml").read_text())["artifacts"]
        with open(project / "dvc.yaml", "a") as f:
            f.write(yaml.safe_dump({"artifacts": entry}, sort_keys=False))
    run(["git", "add", "-A"], project)
    run([*GIT, "commit", "-qm", "deploy stage"], project)
    run(["dvc", "repro", "deploy"], project)
    run(["git", "add", "-A"], project)  # dvc.lock and models/.gitignore
    run([*GIT, "commit", "-qm", "deploy: bundle"], project)  # the commit that holds the bundle's dvc.lock
    run(["dvc", "push", "deploy"], project)
    # The relative URL resolves against .dvc/: a folder next to the project, shared by clones next to it.
    assert (tmp_path / "uniclothdiff-dvc-remote").is_dir()
    return project


def test_a_clone_pulls_the_bundle_from_the_default_remote_and_plans(bundle_dir, study, tmp_path):
    project = deployed_project(tmp_path, bundle_dir)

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


def test_a_robot_host_fetches_the_tagged_bundle_without_a_clone_and_serves_it(bundle_dir, tmp_path):
    project = deployed_project(tmp_path, bundle_dir, artifacts=True)
    run([*GIT, "tag", "-a", "bundle@v1.0.0", "-m", "planner bundle"], project)  # what `--rev v1.0.0` finds
    shutil.rmtree(project / ".dvc" / "cache")  # only the remote, the "shared storage", holds the bundle now
    robot = tmp_path / "robot"
    robot.mkdir()
    storage = f"url={tmp_path / 'uniclothdiff-dvc-remote'}"  # the robot host's URL of the shared storage
    run(["dvc", "artifacts", "get", str(project), "bundle", "--rev", "v1.0.0", "-o", "models/bundle",
         "--remote-config", storage], robot)
    manifest = json.loads((robot / "models" / "bundle" / "manifest.json").read_text())
    assert manifest == json.loads((bundle_dir / "manifest.json").read_text())

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    server = subprocess.Popen([sys.executable, "-m", "uniclothdiff.cli", "serve", "--bundle", "models/bundle",
                               "--port", str(port), "--threads", "1", "--log-level", "warning"], cwd=robot, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline, health = time.monotonic() + 600, None
        while health is None and server.poll() is None and time.monotonic() < deadline:
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=5).json()
            except httpx.HTTPError:
                time.sleep(0.2)
    finally:
        server.terminate()
        _, err = server.communicate(timeout=60)
    assert health is not None, err[-3000:]
    assert health["status"] == "ok" and health["bundle_id"] == manifest["bundle_id"]
