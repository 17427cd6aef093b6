"""The train stages under `dvc repro` in a tiny scratch study: forced reruns, and a SIGKILL mid-training."""
import json
import random
import shlex
import shutil
import signal
import subprocess
import sys

import pytest
import yaml
from helpers import ROOT, run, scratch_study, tiny_params_dict

STEPS = 8  # tiny params checkpoint every 2 steps and log every step
STAGES = {"train_dpm@cloth-diffusion": "dpm-cloth-diffusion", "train_ddm@cloth-diffusion": "ddm-cloth-diffusion",
          "train_gnn@cloth": "gnn-cloth", "train_template_fit@cloth": "template_fit-cloth"}


@pytest.fixture(scope="module", autouse=True)
def _one_thread_per_stage():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("OMP_NUM_THREADS", "1")
        yield


@pytest.fixture(scope="module")
def study(tmp_path_factory, _one_thread_per_stage):
    params = tiny_params_dict()
    params["garments"] = ["cloth"]
    for kind in ("dpm", "ddm", "gnn", "template_fit"):
        params[kind]["steps"] = STEPS
    dst = scratch_study(tmp_path_factory.mktemp("train"), params)
    run(["dvc", "repro", *STAGES], dst)
    return dst


def _lock(study) -> dict:
    return yaml.safe_load((study / "dvc.lock").read_text())["stages"]


def _outs(study, stage: str) -> dict[str, str]:
    """md5 of every output DVC recorded for the stage (weights, metrics, curves; the wall-time file is none)."""
    return {o["path"]: o["md5"] for o in _lock(study)[stage]["outs"]}


def test_forced_repro_of_every_train_stage_twice_gives_the_same_outputs(study):
    before = {s: _outs(study, s) for s in STAGES}
    assert all(any(p.endswith("/plots") for p in outs) for outs in before.values())
    for _ in range(2):
        out = run(["dvc", "repro", "-f", "-s", *STAGES], study)
        assert all(f"Running stage '{s}'" in out for s in STAGES)
        assert {s: _outs(study, s) for s in STAGES} == before


def test_a_stage_killed_mid_training_resumes_to_the_same_outputs(study):
    stage = "train_ddm@cloth-diffusion"
    checkpoint = study / ".checkpoints" / STAGES[stage]
    before = _outs(study, stage)
    metrics_path = study / _lock(study)[stage]["cmd"].split("--metrics ")[1].split()[0]
    metrics = json.loads(metrics_path.read_text())
    kill_at = random.Random(18).randrange(3, STEPS - 1)  # 0-based: at least one checkpoint before it
    shutil.rmtree(checkpoint)  # train from scratch, as the uninterrupted run did
    cmd = shlex.split(_lock(study)[stage]["cmd"])
    assert cmd[0] == "python"
    r = subprocess.run([sys.executable, str(ROOT / "tests" / "kill_at_step.py"), str(kill_at), *cmd[1:]],
                       cwd=study, capture_output=True, text=True, timeout=300)
    assert r.returncode == -signal.SIGKILL, r.stdout + r.stderr
    left = json.loads((checkpoint / "checkpoint" / "state.json").read_text())
    assert 0 < left["step"] <= kill_at < STEPS and len(left["log"]) == left["step"]

    # Forced: else DVC would check out the uninterrupted run's outputs from its cache, as dvc.lock names them.
    out = run(["dvc", "repro", "-f", "-s", stage], study)
    assert f"Running stage '{stage}'" in out
    # Weights, curves and metrics (DVC's hashes) as uninterrupted: the same dvc.lock entry. The measured
    # throughput lives in the stage's timing file, which is no output of the stage.
    after = _outs(study, stage)
    assert after == before
    assert json.loads(metrics_path.read_text()) == metrics
    assert "train_samples_per_s" not in metrics
