"""The train stages under `dvc repro`, in a clone of the finished tiny study (no checkpoints, the study's DVC
cache): a forced rerun from scratch, and a SIGKILL mid-training, give the study's own outputs bit for bit
(same machine, same thread count: tests/conftest.py runs every process on one OpenMP thread)."""
import json
import random
import shlex
import shutil
import signal
import subprocess
import sys

import yaml
from helpers import ROOT, run
from study import STEPS, lock_outs

STAGES = {"train_dpm@cloth-diffusion": "dpm-cloth-diffusion", "train_ddm@cloth-diffusion": "ddm-cloth-diffusion",
          "train_gnn@cloth": "gnn-cloth", "train_template_fit@cloth": "template_fit-cloth"}


def test_a_forced_repro_of_every_train_stage_from_scratch_gives_the_studys_outputs(finished_study, study_copy):
    before = {s: lock_outs(finished_study.root, s) for s in STAGES}
    assert all(any(p.startswith("reports/live/") for p in outs) for outs in before.values())  # dvclive, whole
    assert not (study_copy / ".checkpoints").exists()  # a clone starts without the study's checkpoints
    out = run(["dvc", "repro", "-f", "-s", *STAGES], study_copy)
    assert all(f"Running stage '{s}'" in out for s in STAGES)
    assert {s: lock_outs(study_copy, s) for s in STAGES} == before


def test_a_stage_killed_mid_training_resumes_to_the_same_outputs(finished_study, study_copy):
    stage = "train_ddm@cloth-diffusion"
    checkpoint = study_copy / ".checkpoints" / STAGES[stage]
    before = lock_outs(finished_study.root, stage)
    lock = yaml.safe_load((study_copy / "dvc.lock").read_text())["stages"]
    metrics_path = study_copy / lock[stage]["cmd"].split("--metrics ")[1].split()[0]
    metrics = json.loads(metrics_path.read_text())
    kill_at = random.Random(18).randrange(3, STEPS - 1)  # 0-based: at least one checkpoint before it
    shutil.rmtree(checkpoint, ignore_errors=True)  # train from scratch, as the uninterrupted run did
    cmd = shlex.split(lock[stage]["cmd"])
    assert cmd[0] == "python"
    r = subprocess.run([sys.executable, str(ROOT / "tests" / "kill_at_step.py"), str(kill_at), *cmd[1:]],
                       cwd=study_copy, capture_output=True, text=True, timeout=1800)
    assert r.returncode == -signal.SIGKILL, r.stdout + r.stderr
    left = json.loads((checkpoint / "checkpoint" / "state.json").read_text())
    assert 0 < left["step"] <= kill_at < STEPS and len(left["log"]) == left["step"]

    # Forced: else DVC would check out the uninterrupted run's outputs from its cache, as dvc.lock names them.
    out = run(["dvc", "repro", "-f", "-s", stage], study_copy)
    assert f"Running stage '{stage}'" in out
    # Weights, curves and metrics (DVC's hashes) as uninterrupted: the same dvc.lock entry. The measured
    # throughput lives in the stage's timing file, which is no output of the stage.
    assert lock_outs(study_copy, stage) == before
    assert json.loads(metrics_path.read_text()) == metrics
    assert "train_samples_per_s" not in metrics
