"""The scaling collector on a small fake `dvc exp show --json` (DVC 3 layout) with known power laws: the
experiments read back by name under their baseline commit, refused where one is missing or failed."""
import json
import subprocess
import sys

import pytest

from uniclothdiff.report.scaling import collect, crossing, power_law, render, select, write_scaling

# Dynamics: DDM 4000 n^-0.5, Transformer 3000 n^-0.3, GNN 2000 n^-0.2 (n = training transitions).
LAWS = {"ddm": (4000.0, -0.5), "transformer": (3000.0, -0.3), "gnn": (2000.0, -0.2),
        "dpm": (9000.0, -0.4), "template_fit": (5000.0, -0.1)}


def _metrics(subset: float, g: str = "cloth") -> dict:
    n_dyn, n_per = int(800 * subset), int(100 * subset)
    law = lambda m, n: LAWS[m][0] * n ** LAWS[m][1]  # noqa: E731
    mse = lambda m, n: {"mse_mm2": {"mean": law(m, n), "ci95": 0.1 * law(m, n), "n": 10}}  # noqa: E731
    per_t = {"transformer": law("dpm", n_per) * 1.5}  # the perception Transformer: 1.5x the DPM at every size
    return {
        f"reports/metrics/train_ddm-{g}-diffusion.json": {"data": {"train_transitions": n_dyn, "train_items": 7}},
        f"reports/metrics/train_dpm-{g}-diffusion.json": {"data": {"train_items": n_per}},
        f"reports/metrics/{g}/dynamics_gt.json": {"data": {"methods": {m: mse(m, n_dyn) for m in
                                                                      ("ddm", "transformer", "gnn")}}},
        f"reports/metrics/{g}/perception.json": {"data": {"methods": {
            "dpm": mse("dpm", n_per), "template_fit": mse("template_fit", n_per),
            "transformer": {"mse_mm2": {"mean": per_t["transformer"], "ci95": None, "n": 10}}}}},
    }


def _state(rev: str, subset: float, name=None) -> dict:
    return {"rev": rev, "name": name, "error": None, "experiments": None,
            "data": {"rev": rev, "timestamp": "2026-12-16T00:00:00", "meta": {},
                     "params": {"params.yaml": {"data": {"train_subset": subset, "seed": 0}}},
                     "metrics": _metrics(subset), "deps": {}, "outs": {}}}


BASE = "a" * 40
SHARES = (0.125, 0.25, 0.5, 1.0)
NAMES = [f"scale-{s}" for s in SHARES]


def fake_exp_show() -> list:
    """The baseline (subset 1), its scale-<share> experiments, a failed one, one still queued and an
    unrelated finished one at another size, all on the same commit; an older commit with its own scale-0.5."""
    baseline = _state(BASE, 1.0)
    baseline["experiments"] = [{"name": f"scale-{s}", "executor": None,
                                "revs": [_state(f"{k}" * 40, s, f"scale-{s}")]}
                               for k, s in enumerate(SHARES)]
    failed = _state("f" * 40, 0.75, "broken")
    failed["error"] = {"msg": "stage failed", "type": "ReproductionError"}
    queued = _state("e" * 40, 0.625, "waiting")
    baseline["experiments"] += [{"name": "broken", "executor": None, "revs": [failed]},
                                {"name": "waiting", "executor": {"state": "queued"}, "revs": [queued]},
                                {"name": "unrelated", "executor": None, "revs": [_state("d" * 40, 0.375)]}]
    older = _state("b" * 40, 1.0)
    older["experiments"] = [{"name": "scale-0.5", "executor": None, "revs": [_state("c" * 40, 0.5, "scale-0.5")]}]
    workspace = _state("workspace", 1.0)
    return [workspace, baseline, older]


def collected() -> dict:
    return collect(select(fake_exp_show(), BASE, NAMES), ["cloth"])


def test_the_collector_reads_the_baseline_and_the_named_experiments_once_per_training_size():
    c = collected()
    ddm = c["cloth"]["dynamics"]["ddm"]
    assert [p.size for p in ddm] == [100, 200, 400, 800]  # the subset-1 experiment repeats the baseline's size
    assert ddm[0].experiment == "scale-0.125" and ddm[-1].experiment == "aaaaaaa"  # the baseline came first
    assert all(p.size != 300 for p in ddm)  # an unrelated experiment on the same commit is not read
    assert [p.size for p in c["cloth"]["perception"]["template_fit"]] == [12, 25, 50, 100]
    assert [n for n, _ in select(fake_exp_show(), "aaaa", ["scale-0.5"])] == ["aaaaaaa", "scale-0.5"]


def test_an_expected_experiment_missing_or_failed_is_refused_in_one_line_naming_it():
    with pytest.raises(ValueError) as err:
        select(fake_exp_show(), BASE, ["scale-0.25", "broken", "scale-7", "waiting"])
    msg = str(err.value)
    assert "\n" not in msg and "scale-0.25" not in msg  # the finished one is not named
    assert "broken failed (ReproductionError: stage failed)" in msg and "scale-7 missing" in msg
    assert "waiting queued" in msg
    with pytest.raises(ValueError, match="--baseline cccc is not a revision"):
        select(fake_exp_show(), "cccc", NAMES)
    # The older commit's scale-0.5 is its own: under it, the others are missing.
    with pytest.raises(ValueError, match="scale-0.125 missing"):
        select(fake_exp_show(), "b" * 40, NAMES)


def test_the_fitted_power_laws_and_their_crossing_are_the_generating_ones():
    c = collected()
    fits = {m: power_law(c["cloth"]["dynamics"][m]) for m in ("ddm", "transformer", "gnn")}
    for m, fit in fits.items():
        assert fit["a"] == pytest.approx(LAWS[m][0], rel=1e-6) and fit["b"] == pytest.approx(LAWS[m][1], abs=1e-9)
        assert fit["b_se"] == pytest.approx(0.0, abs=1e-6) and fit["sizes"] == (100, 800)
    # 4000 n^-0.5 = 2000 n^-0.2  <=>  n = 2^(1/0.3)
    assert crossing(fits["gnn"], fits["ddm"]) == pytest.approx(2 ** (1 / 0.3), rel=1e-6)
    assert power_law(c["cloth"]["dynamics"]["ddm"][:1]) is None
    per = {m: power_law(c["cloth"]["perception"][m]) for m in ("dpm", "transformer")}
    assert crossing(per["dpm"], per["transformer"]) is None  # parallel: the ratio is 1.5 at every size


def test_the_table_states_points_fits_and_crossings():
    md = render(collected(), "bash scripts/scaling")
    assert "## cloth: dynamics (training transitions)" in md and "`bash scripts/scaling`" in md
    assert "| 800 | 141 ± 14.1 | 404 ± 40.4 | 525 ± 52.5 |" in md  # 4000 800^-0.5, 3000 800^-0.3, 2000 800^-0.2
    assert "4000 n^(-0.50 ± 0.00)" in md
    assert "GNN and DDM fits cross at: 10 (extrapolated)" in md  # 2^(1/0.3) = 10.1, below the measured 100
    assert "Transformer and DPM fits cross at: none" in md


def test_the_verb_writes_table_and_figure_from_a_saved_json_and_refuses_other_json(tmp_path):
    import yaml
    from helpers import tiny_params_dict

    exp = tmp_path / "exp.json"
    exp.write_text(json.dumps(fake_exp_show()))
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({**tiny_params_dict(), "garments": ["cloth"]}))
    run = lambda *a: subprocess.run([sys.executable, "-m", "uniclothdiff.cli", "scaling", "--params",  # noqa: E731
                                     str(params), "--reports", str(tmp_path / "reports"), "--baseline", BASE,
                                     *a], capture_output=True, text=True)
    names = [a for n in NAMES for a in ("--experiment", n)]
    done = run("--exp-show", str(exp), *names)
    assert done.returncode == 0, done.stderr
    assert "dynamics 4 training sizes (100 to 800); perception 4 training sizes (12 to 100)" in done.stdout
    assert (tmp_path / "reports" / "figures" / "scaling.png").stat().st_size > 10_000
    assert "## cloth: perception" in (tmp_path / "reports" / "scaling.md").read_text()
    bad = tmp_path / "bad.json"
    bad.write_text('{"not": "a list"}')
    done = run("--exp-show", str(bad), *names)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "--exp-show" in done.stderr
    # A failed expected experiment: one line naming it, and nothing written.
    done = subprocess.run([sys.executable, "-m", "uniclothdiff.cli", "scaling", "--params", str(params),
                           "--reports", str(tmp_path / "r3"), "--baseline", BASE, "--exp-show", str(exp), *names,
                           "--experiment", "broken"], capture_output=True, text=True)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "broken failed" in done.stderr and not (tmp_path / "r3").exists()
    # A baseline whose commit lacks the detail files (here: no commit at all): one line naming both.
    with pytest.raises(ValueError, match=f"experiment commit {BASE[:7]} has no reports/metrics/train_ddm"):
        write_scaling([{"rev": BASE, "data": {"params": {}}}], ["cloth"], tmp_path / "r2", "x", BASE, [])
    assert not (tmp_path / "r2").exists()


def test_detail_files_that_dvc_does_not_list_are_read_from_each_experiments_commit(tmp_path, monkeypatch):
    """The study's DVC metrics are the headline files only, so `dvc exp show` lists no train or evaluate
    detail file: the collector reads them from each experiment's commit (they are git-tracked outputs)."""
    git = lambda *a: subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True,  # noqa: E731
                                    text=True).stdout.strip()
    git("init", "-q")
    revs = {}
    for subset in (0.5, 1.0):
        for path, content in _metrics(subset).items():
            (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / path).write_text(json.dumps(content["data"]))
        git("add", "-A")
        git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", f"subset {subset}")
        revs[subset] = git("rev-parse", "HEAD")
    base = _state(revs[1.0], 1.0)
    base["data"]["metrics"] = {}
    half = _state(revs[0.5], 0.5, "scale-0.5")
    half["data"]["metrics"] = {}
    base["experiments"] = [{"name": "scale-0.5", "executor": None, "revs": [half]}]
    monkeypatch.chdir(tmp_path)
    c = collect(select([base], revs[1.0], ["scale-0.5"]), ["cloth"])
    assert [p.size for p in c["cloth"]["dynamics"]["ddm"]] == [400, 800]
    assert c["cloth"]["perception"]["dpm"][0].mean == pytest.approx(9000.0 * 50 ** -0.4)
