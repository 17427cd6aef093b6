"""Tests for uniclothdiff.train.loop (the shared training loop) and uniclothdiff.train.checkpoint."""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

import train_helpers as h
from uniclothdiff.train.checkpoint import CheckpointError, find_checkpoint, read_tensors
from uniclothdiff.train.loop import batch_indices, ema_decay_at, load_weights, lr_factor, save_weights, train

REPO_ROOT = Path(__file__).resolve().parents[1]



cfg_ = h.config


def full_mse(model) -> float:
    data = h.Regression()
    with torch.no_grad():
        return torch.nn.functional.mse_loss(model(data.x), data.y).item()


def states_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_loss_drops(tmp_path):
    model = h.make_model()
    before = full_mse(model)
    res = train(model, h.Regression(), h.mse, cfg_(steps=80, batch_size=16, checkpoint_every=0), tmp_path)
    assert res.steps_done == 80 and res.resumed_from is None
    assert full_mse(model) < 0.5 * before
    assert full_mse(res.model) < 0.5 * before
    assert not res.model.training and math.isfinite(res.final_loss)
    assert "summary" in res.history[-1] and "finished at step 80/80" in res.history[-1]["summary"]


def test_bf16_autocast_on_cpu(tmp_path):
    res = train(h.make_model(), h.Regression(), h.mse, cfg_(steps=5, precision="bf16"), tmp_path)
    assert math.isfinite(res.final_loss) and "bf16 on cpu" in res.history[-1]["summary"]
    assert all(v.dtype == torch.float32 for v in res.model.state_dict().values())


def test_lr_schedule():
    cfg = cfg_(steps=110, batch_size=1, warmup_steps=10, min_lr_ratio=0.1)
    assert lr_factor(0, cfg) == pytest.approx(0.1)
    assert lr_factor(4, cfg) == pytest.approx(0.5)
    assert lr_factor(9, cfg) == pytest.approx(1.0)
    assert lr_factor(10, cfg) == pytest.approx(1.0)
    mid = 10 + (110 - 1 - 10) / 2
    assert lr_factor(int(mid), cfg) == pytest.approx(0.55, abs=0.02)  # half-way down the cosine
    assert lr_factor(109, cfg) == pytest.approx(0.1)
    factors = [lr_factor(s, cfg) for s in range(10, 110)]
    assert all(a >= b for a, b in zip(factors, factors[1:]))


def test_logged_lr_follows_schedule(tmp_path):
    cfg = cfg_(steps=20, log_every=1, checkpoint_every=0)
    res = train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path)
    rows = [r for r in res.history if "lr" in r]
    assert [r["step"] for r in rows] == list(range(1, 21))
    for r in rows:  # the lr logged at step s (1-based) is the one that step used
        assert r["lr"] == pytest.approx(cfg.lr * lr_factor(r["step"] - 1, cfg))
    assert rows[-1]["lr"] == pytest.approx(cfg.lr * cfg.min_lr_ratio)


def test_ema_first_step_and_tracking(tmp_path):
    model = h.make_model()
    w0 = {k: v.clone() for k, v in model.state_dict().items()}
    res = train(model, h.Regression(), h.mse, cfg_(steps=1, checkpoint_every=0), tmp_path / "one")
    d = ema_decay_at(0, cfg_())
    assert d == pytest.approx(0.1)
    for k, w1 in model.state_dict().items():
        assert torch.allclose(res.model.state_dict()[k], d * w0[k] + (1 - d) * w1, atol=1e-7)

    model = h.make_model()
    cfg = cfg_(steps=60, ema_decay=0.9, checkpoint_every=0)
    res = train(model, h.Regression(), h.mse, cfg, tmp_path / "many")
    raw, ema = model.state_dict(), res.model.state_dict()
    key = "0.weight"
    assert not torch.equal(raw[key], ema[key])
    # The EMA lags the raw weights but follows them: much closer to them than to the start.
    assert (raw[key] - ema[key]).norm() < 0.5 * (raw[key] - w0[key]).norm()
    assert ema[key].dtype == torch.float32 and not any(p.requires_grad for p in res.model.parameters())


def test_batches_cover_the_global_batch():
    cfg = cfg_(steps=10, batch_size=12, grad_accum=3)
    for step in (0, 5):  # 12 * 5 = 60 crosses the 64-item epoch boundary
        full = [i for m in batch_indices(step, cfg_(steps=10, batch_size=12), h.N_ITEMS) for i in m]
        split = [i for r in range(2) for m in batch_indices(step, cfg, h.N_ITEMS, r, 2) for i in m]
        assert split == full and all(len(m) == 2 for m in batch_indices(step, cfg, h.N_ITEMS, 1, 2))
    epoch0 = [i for s in range(8) for m in batch_indices(s, cfg_(steps=10, batch_size=8), 64) for i in m]
    assert sorted(epoch0) == list(range(64))


def test_grad_accumulation_matches_full_batch(tmp_path):
    a, b = h.make_model(), h.make_model()
    ra = train(a, h.Regression(), h.mse, cfg_(steps=6, grad_accum=2, log_every=1), tmp_path / "a")
    rb = train(b, h.Regression(), h.mse, cfg_(steps=6, log_every=1), tmp_path / "b")
    for k, v in a.state_dict().items():
        assert torch.allclose(v, b.state_dict()[k], atol=1e-6), k
        assert torch.allclose(ra.model.state_dict()[k], rb.model.state_dict()[k], atol=1e-6), k
    assert ra.final_loss == pytest.approx(rb.final_loss, rel=1e-5)
    norms = [[r["grad_norm"] for r in res.history if "grad_norm" in r] for res in (ra, rb)]
    assert norms[0] == pytest.approx(norms[1], rel=1e-5)  # Adam would hide a mis-scaled gradient


def _loss_rows(live: Path) -> str:
    return (live / "plots" / "metrics" / "train" / "loss.tsv").read_text()


def _curves(live: Path) -> dict[str, bytes]:
    """Every file dvclive wrote (the plots folder DVC tracks, and metrics.json)."""
    return {str(p.relative_to(live)): p.read_bytes() for p in sorted(live.rglob("*")) if p.is_file()}


def test_resume_is_bitwise_exact(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # keep dvclive away from this repository's .dvc
    cfg = cfg_(steps=40, checkpoint_every=10, log_every=5)
    run = dict(loss_fn=h.noisy_mse, val_fn=h.val_mse, cfg=cfg)  # input noise + dropout exercise the RNGs

    ref_model = h.make_model(dropout=0.2)
    ref = train(ref_model, h.Regression(), out_dir=tmp_path / "ref", live_dir=tmp_path / "ref_live", **run)

    out, live = tmp_path / "cut", tmp_path / "cut_live"
    first = train(h.make_model(dropout=0.2), h.Regression(), out_dir=out, live_dir=live, stop_after=20, **run)
    assert first.steps_done == 20 and "stopped at step 20/40" in first.history[-1]["summary"]
    kept = tmp_path / "step20"
    shutil.copytree(out / "checkpoint", kept)
    # Run on to 30, then put the step-20 checkpoint back: as if killed at ~27 after logging step 25.
    train(h.make_model(dropout=0.2), h.Regression(), out_dir=out, live_dir=live, stop_after=30, **run)
    shutil.rmtree(out / "checkpoint")
    shutil.copytree(kept, out / "checkpoint")

    model = h.make_model(seed=99, dropout=0.2)  # a fresh instance with other weights
    res = train(model, h.Regression(), out_dir=out, live_dir=live, **run)
    assert res.resumed_from == 20 and res.steps_done == 40
    assert states_equal(model.state_dict(), ref_model.state_dict())
    assert states_equal(res.model.state_dict(), ref.model.state_dict())
    assert res.final_loss == ref.final_loss
    assert res.history[:-1] == ref.history[:-1]  # the rows logged before the resume come from the checkpoint
    assert _loss_rows(live).count("\n25\t") == 1  # step 25, logged by the killed run, is not doubled
    assert _curves(live) == _curves(tmp_path / "ref_live") and len(_curves(live)) == 5

    # A finished checkpoint trains nothing but gives back everything: weights, loss, history, curves.
    shutil.rmtree(live)
    again = train(h.make_model(seed=5, dropout=0.2), h.Regression(), out_dir=out, live_dir=live, **run)
    assert again.resumed_from == 40 and again.steps_done == 40
    assert states_equal(again.model.state_dict(), ref.model.state_dict())
    assert (again.final_loss, again.history[:-1], again.train_s) == (res.final_loss, res.history[:-1], res.train_s)
    assert again.train_s > 0 and _curves(live) == _curves(tmp_path / "ref_live")

    folder = out / "checkpoint"
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["model.safetensors", "ema.safetensors", "optimizer.safetensors", "rng.safetensors", "state.json"])
    assert not [p for p in out.iterdir() if p.name.startswith(".checkpoint")]
    state = json.loads((folder / "state.json").read_text())
    assert state["step"] == 40 and state["epoch"] == 40 * 8 // 64 and state["config"]["steps"] == 40
    assert state["scheduler"]["last_epoch"] == 40
    opt = load_file(folder / "optimizer.safetensors")
    assert {"state.0.exp_avg", "state.0.exp_avg_sq", "state.0.step"} <= opt.keys()
    assert load_file(folder / "rng.safetensors")["cpu"].dtype == torch.uint8


def test_resume_with_another_config_is_refused(tmp_path):
    train(h.make_model(), h.Regression(), h.mse, cfg_(steps=10), tmp_path, stop_after=5)
    with pytest.raises(CheckpointError, match=r"another config \(lr: 0.01 -> 0.02\)"):
        train(h.make_model(), h.Regression(), h.mse, cfg_(steps=10, lr=2e-2), tmp_path)
    res = train(h.make_model(), h.Regression(), h.mse, cfg_(steps=10, log_every=1), tmp_path)  # logging is free
    assert res.resumed_from == 5


def test_interrupted_swap_falls_back_to_old_checkpoint(tmp_path):
    train(h.make_model(), h.Regression(), h.mse, cfg_(steps=10), tmp_path, stop_after=5)
    os.replace(tmp_path / "checkpoint", tmp_path / ".checkpoint.old")  # killed between the renames
    (tmp_path / ".checkpoint.tmp-1").mkdir()  # and a half-written folder from another kill
    assert find_checkpoint(tmp_path) == tmp_path / ".checkpoint.old"
    res = train(h.make_model(), h.Regression(), h.mse, cfg_(steps=10), tmp_path)
    assert res.resumed_from == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint"]
    (tmp_path / "checkpoint" / "ema.safetensors").unlink()
    with pytest.raises(CheckpointError, match="incomplete checkpoint .*missing ema.safetensors"):
        train(h.make_model(), h.Regression(), h.mse, cfg_(steps=10), tmp_path)


def test_the_run_config_is_the_params_section_word_for_word(tmp_path):
    import dataclasses

    from helpers import default_params_dict
    from uniclothdiff.config import parse_params
    from uniclothdiff.registry import KINDS
    from uniclothdiff.train.fitting import train_config
    from uniclothdiff.train.loop import ADAM_BETAS

    params = parse_params(default_params_dict())
    for kind in KINDS:
        mp = getattr(params, kind)
        got = dataclasses.asdict(train_config(mp, 7))
        assert got.pop("betas") == ADAM_BETAS and got.pop("seed") == 7 and got.pop("val_every") == mp.checkpoint_every
        assert got == {k: getattr(mp, k) for k in got}
    assert cfg_(steps=1, batch_size=4, betas=[0.9, 0.95]).betas == (0.9, 0.95)
    with pytest.raises(ValueError, match="loss_fn must return a scalar"):
        train(h.make_model(), h.Regression(), lambda m, b, g: m(b["x"]), cfg_(steps=1), tmp_path)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_process_ddp_matches_one_process(tmp_path, monkeypatch):
    for var in ("WORLD_SIZE", "RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        monkeypatch.delenv(var, raising=False)
    h.main([str(tmp_path / "one"), str(tmp_path / "one.safetensors"), "3", "8", "1"])
    env = {k: v for k, v in os.environ.items() if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK")}
    env.update(OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={_free_port()}", str(REPO_ROOT / "tests" / "train_helpers.py"),
           str(tmp_path / "two"), str(tmp_path / "two.safetensors"), "3", "8", "2"]  # no_sync path too
    proc = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    one, two = load_file(tmp_path / "one.safetensors"), load_file(tmp_path / "two.safetensors")
    assert one.keys() == two.keys() and any(k.startswith("ema.") for k in one) and len(one["grad_norm"]) == 3
    for k in one:
        assert torch.allclose(one[k], two[k], atol=1e-6, rtol=0), k
    assert json.loads((tmp_path / "two" / "checkpoint" / "state.json").read_text())["world_size"] == 2


def test_dvclive_metrics_without_touching_dvc(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / ".dvc").mkdir(parents=True)
    (repo / ".dvc" / "config").write_text("")
    (repo / "dvc.yaml").write_text("stages: {}\n")
    monkeypatch.chdir(repo)  # dvclive looks for the DVC repo from the working directory
    live = repo / "live"
    cfg = cfg_(steps=10, log_every=2, val_every=5, checkpoint_every=0)
    res = train(h.make_model(), h.Regression(), h.mse, cfg, repo / "out", val_fn=h.val_mse, live_dir=live)
    metrics = json.loads((live / "metrics.json").read_text())
    assert metrics["step"] == 10 and set(metrics) >= {"train", "lr", "grad_norm", "val"}
    rows = _loss_rows(live).splitlines()
    assert rows[0] == "step\tloss" and [r.split("\t")[0] for r in rows[1:]] == ["2", "4", "6", "8", "10"]
    val = (live / "plots" / "metrics" / "val" / "mse.tsv").read_text().splitlines()
    assert [r.split("\t")[0] for r in val[1:]] == ["5", "10"]
    assert (live / "plots" / "metrics" / "lr.tsv").is_file()
    assert (live / "plots" / "metrics" / "grad_norm.tsv").is_file()
    assert (repo / "dvc.yaml").read_text() == "stages: {}\n"
    assert not list(live.rglob("dvc.yaml")) and not (repo / ".git").exists()
    assert [r["val/mse"] for r in res.history if "val/mse" in r] == pytest.approx(
        [float(v.split("\t")[1]) for v in val[1:]])


def test_save_load_weights_round_trip_and_errors(tmp_path):
    model = h.make_model()
    stats = {"mean": torch.arange(4.0), "std": torch.ones(4)}
    save_weights(model, tmp_path / "w", {"hidden": 32, "kind": "mlp"}, stats)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.json", "w.safetensors"]
    other = h.make_model(seed=7)
    config, extra = load_weights(other, tmp_path / "w")
    assert config == {"hidden": 32, "kind": "mlp"} and states_equal(extra, stats)
    assert states_equal(other.state_dict(), model.state_dict())
    assert "stats.mean" in read_tensors(tmp_path / "w.safetensors")
    assert load_weights(None, tmp_path / "w", config_only=True) == ({"hidden": 32, "kind": "mlp"}, {})

    with pytest.raises(CheckpointError, match="does not fit Sequential: unexpected keys 1.bias") as err:
        load_weights(torch.nn.Sequential(torch.nn.Linear(h.N_IN, 32)), tmp_path / "w")
    assert "\n" not in str(err.value)
    narrow = torch.nn.Sequential(torch.nn.Linear(h.N_IN, 16), torch.nn.LayerNorm(16), torch.nn.GELU(),
                                 torch.nn.Dropout(0.0), torch.nn.Linear(16, 1))
    with pytest.raises(CheckpointError, match=r"has shape \(32.*\) in the file but \(16.*\) in the model"):
        load_weights(narrow, tmp_path / "w")
    with pytest.raises(ValueError, match="collide"):
        save_weights(torch.nn.ModuleDict({"stats": torch.nn.Linear(1, 1)}), tmp_path / "c", {},
                     {"weight": torch.ones(1)})

    data = bytearray((tmp_path / "w.safetensors").read_bytes())
    data[-1] ^= 0xFF
    (tmp_path / "w.safetensors").write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="does not match .*w.json"):
        load_weights(model, tmp_path / "w")
    (tmp_path / "w.json").unlink()
    with pytest.raises(CheckpointError, match=r"missing file .*w\.json"):
        load_weights(model, tmp_path / "w")
