"""The tiny study end to end (tests/study.py: built once per run by `dvc repro`, shared by these tests), and
what a change to it reruns (in a clone of it that shares its DVC cache)."""
import json
import shutil

import yaml
from helpers import run
from study import GARMENTS, LONG_SLEEVE, STEPS, set_params, stages_run

from uniclothdiff.data import read_episodes, read_observations


def test_dvc_repro_runs_the_study_and_a_second_repro_is_a_no_op(finished_study):
    out, project = finished_study.first_repro, finished_study.root
    assert "Traceback" not in out and "ERROR" not in out
    episodes = list(read_episodes(project / "data" / "simulate" / "cloth"))
    assert len(episodes) == 4
    # Two perception states, plus the first two frames of every episode (perceived histories of all splits),
    # plus one mid-manipulation frame of every training episode (fuse.manipulation_frames).
    n_train = sum(e.split == "train" for e in episodes)
    assert len(list(read_observations(project / "data" / "fuse" / "cloth"))) == 2 + 4 * 2 + n_train
    assert "Running stage" not in finished_study.second_repro


def test_a_long_sleeve_garment_runs_from_assets_to_the_report(finished_study):
    """A garment whose key holds a hyphen: every stage of it ran, and the report has its rows."""
    project, g = finished_study.root, LONG_SLEEVE
    ran = stages_run(finished_study.first_repro)
    for stage in ("assets", f"simulate@{g}", f"fuse@{g}", f"train_dpm@{g}-diffusion", f"train_dpm@{g}-regression",
                  f"train_ddm@{g}-diffusion", f"train_ddm@{g}-regression", f"train_gnn@{g}",
                  f"train_template_fit@{g}", f"evaluate@{g}", f"plan@{g}", f"headline@{g}", "deploy", "report"):
        assert stage in ran, stage
    metrics = project / "reports" / "metrics" / g
    assert json.loads((metrics / "dynamics_gt.json").read_text())["horizon"] >= 1
    assert (metrics / "plan.json").exists()
    assert json.loads((metrics / "headline.json").read_text())["fold"]["ddm+dpm"]["trials"] >= 1
    assert f"| {g} |" in (project / "reports" / "tables.md").read_text()
    bundle = json.loads((project / "models" / "bundle" / "manifest.json").read_text())
    assert list(bundle["garments"]) == list(GARMENTS)
    assert {f"{g}/{kind}/model.safetensors" for g in GARMENTS for kind in ("dpm", "ddm")} <= set(bundle["files"])


def test_all_four_models_are_trained_with_ema_weights_and_dvclive_curves(finished_study):
    project = finished_study.root
    for kind in ("dpm", "ddm"):
        for variant in ("diffusion", "regression"):
            model = project / "models" / kind / f"cloth-{variant}"
            assert (model / "model.safetensors").exists() and (model / "model.json").exists()
            live = project / "reports" / "live" / f"train_{kind}-cloth-{variant}" / "plots" / "metrics"
            assert (live / "train" / "loss.tsv").exists()
            metrics = json.loads((project / "reports" / "metrics" / f"train_{kind}-cloth-{variant}.json").read_text())
            assert metrics["steps"] == STEPS


def test_baselines_are_trained_and_evaluate_writes_every_table(finished_study):
    project = finished_study.root
    for kind in ("gnn", "template_fit"):
        assert (project / "models" / kind / "cloth" / "model.safetensors").exists()
    metrics = project / "reports" / "metrics" / "cloth"
    perception = json.loads((metrics / "perception.json").read_text())
    # A diffusion model's row scores its first sample; <name>_mean scores the mean of its samples; <name>_projected
    # its first sample strain-projected (evaluate.projection_sweeps > 0 in the tiny params, as in the default).
    methods = {"dpm", "transformer", "template_fit"}
    assert set(perception["methods"]) == {"dpm_mean", *methods, *(f"{m}_projected" for m in methods)}
    assert set(perception["plausibility"]) == {"truth", *perception["methods"]}
    assert "real_world" not in perception  # no captures ingested
    references = {"no_motion", "constant_velocity"}
    for key, methods in (("dynamics_gt", {"ddm", "ddm_mean", "transformer", "gnn", *references}),
                         ("dynamics_perceived", {"ddm", "ddm_mean", "transformer", "gnn", "analytical", *references})):
        table = json.loads((metrics / f"{key}.json").read_text())
        assert set(table["methods"]) == methods
        assert table["horizon"] >= 1 and table["episodes"] == 1
        for row in table["methods"].values():
            assert all(row[m]["mean"] >= 0 for m in ("mse_mm2", "cd_mm", "emd_mm"))
        lines = (project / "reports" / "plots" / "cloth" / f"{key}.csv").read_text().splitlines()
        assert lines[0].startswith("step,") and len(lines) == 1 + table["horizon"]
    # The study's DVC metrics are the headline files (the detail files above are outputs, not metrics).
    shown = json.JSONDecoder().raw_decode(run(["dvc", "metrics", "show", "--json"], project))[0]
    files = {f for rev in shown.values() for f in rev["data"]}
    assert files == {f"reports/metrics/{g}/headline.json" for g in GARMENTS}
    text = json.dumps(shown)
    for name in ("gnn_over_ddm_gt", "transformer_over_ddm_perceived", "template_fit_over_dpm_perception",
                 "no_motion_over_ddm_perceived", "ddm+dpm_minus_gnn+dpm", "emd_mm"):
        assert name in text
    # (The plots of the T-shirt, not in this scratch study's garments, are reported missing after the JSON.)
    plots = json.JSONDecoder().raw_decode(run(["dvc", "plots", "show", "--json"], project))[0]
    assert "dynamics_gt_cloth" in plots["data"] and "dynamics_perceived_cloth" in plots["data"]


def test_plan_writes_the_manipulation_tables_and_curves(finished_study):
    project = finished_study.root
    plan = json.loads((project / "reports" / "metrics" / "cloth" / "plan.json").read_text())
    assert plan["table2_task_occlusion"]["pull"]["self"]["trials"] == 1  # tiny: 1 trial per task
    assert set(plan["table3_variants"]) == {f"{d}+{p}" for d in ("ddm", "transformer", "gnn")
                                            for p in ("dpm", "transformer")}
    assert all(v["trials"] == 1 for v in plan["table3_variants"].values())
    assert set(plan["embodiment"]) == {"gripper", "hand"} and set(plan["uncertainty_aware"]) == {"off", "on"}
    trials = json.loads((project / "reports" / "plots" / "cloth" / "plan_trials.json").read_text())
    assert len(trials) == plan["trials"] == 1 + 5 + 1 + 1
    for r in trials:
        assert len(r["emd_per_step_mm"]) == r["steps"] + 1 and r["final_emd_mm"] >= 0
    mean = (project / "reports" / "plots" / "cloth" / "plan_emd_mean.csv").read_text().splitlines()
    assert mean[0].split(",")[0] == "step" and "ddm+dpm" in mean[0] and "gnn+transformer" in mean[0]
    rates = (project / "reports" / "plots" / "cloth" / "plan_threshold.csv").read_text().splitlines()
    assert rates[0] == "threshold_mm,success_rate" and len(rates) == 1 + len(plan["success_vs_threshold"])


def test_report_writes_every_table_and_figure_from_therun(finished_study, tmp_path):
    project = finished_study.root
    md = (project / "reports" / "tables.md").read_text()
    for heading in ("## Table 1", "## Table 2", "## Table 3", "## Table 4", "## Table 5", "## Ratios"):
        assert heading in md
    # The stages' wall times: side outputs in no dvc.lock entry, tabled apart from the results by `timings`.
    lock = yaml.safe_load((project / "dvc.lock").read_text())["stages"]
    paths = [e["path"] for s in lock.values() for key in ("deps", "outs") for e in s.get(key, [])]
    assert "reports/tables.md" in paths and not any(p.startswith("reports/timings") for p in paths)
    shutil.copytree(project / "reports" / "timings", tmp_path / "timings")  # (the verb writes beside them)
    run(["python", "-m", "uniclothdiff.cli", "timings", "--reports", str(tmp_path)], project)
    timings = (tmp_path / "timings.md").read_text()
    assert "| simulate@cloth |" in timings and "| train_dpm@cloth-diffusion |" in timings and "| report |" in timings
    assert "| simulate@cloth |" not in md and "(timings.md)" in md and "wall_s" not in md
    t4 = md.split("## Table 4")[1].split("## Table 5")[0]
    assert "| cloth | **DDM** | " in t4 and "n/a" not in t4
    figures = project / "reports" / "figures" / "results"
    for name in ("dynamics_mse", "rollouts_gt_cloth", "rollouts_perceived_cloth", "state_estimation_cloth",
                 "plan_trial_cloth", "planning"):
        assert (figures / f"{name}.png").stat().st_size > 5000
        assert f"figures/results/{name}.png" in md
    plots = json.JSONDecoder().raw_decode(run(["dvc", "plots", "show", "--json"], project))[0]
    assert any("figures/results/planning.png" in key for key in plots["data"])


def _exp_revs(shown) -> dict[str, dict]:
    """{experiment name: its record} from `dvc exp show --json`."""
    out = {}

    def walk(x):
        if isinstance(x, dict):
            if x.get("name") and "data" in x and x.get("rev") != "workspace":
                out[x["name"]] = x
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
    walk(shown)
    return out


def test_queued_experiments_run_their_own_code_and_params(study_copy):
    """(The longest of the clone tests: first of them, for the two workers' balance.)

    `dvc exp run --queue` runs each experiment in a copy of the repository: it must import the copy's
    package (the code DVC hashed), not the installed one (tests run with an editable install elsewhere)."""
    import time

    project = study_copy
    stage = project / "uniclothdiff" / "report" / "stage.py"
    original = stage.read_text()
    title = "# Results of this run, next to the paper's"
    assert title in original
    stage.write_text(original.replace(title, title + " (queued code)"))
    run(["dvc", "exp", "run", "--queue", "--name", "code", "report"], project)
    stage.write_text(original)
    # A deploy limit: the report reads every param, and deploy is no stage the report depends on, so this
    # experiment runs the report alone (quick) with its own params.
    run(["dvc", "exp", "run", "--queue", "--name", "params", "-S", "deploy.max_points=4321", "report"], project)
    run(["dvc", "queue", "start", "--jobs", "1"], project)
    deadline = time.time() + 1800  # far above the minute or two it takes
    while any(w in (status := run(["dvc", "queue", "status"], project)) for w in ("Queued", "Running")):
        assert time.time() < deadline, status
        if "Running" not in status and "Worker status: 0 active" in status:
            # DVC's worker can exit on a status check that finds no task while one is still queued.
            run(["dvc", "queue", "start", "--jobs", "1"], project)
        time.sleep(2)
    status = run(["dvc", "queue", "status"], project)
    assert "Failed" not in status, status + run(["dvc", "queue", "logs", "code"], project)
    exps = _exp_revs(json.JSONDecoder().raw_decode(run(["dvc", "exp", "show", "--json"], project))[0])
    assert {"code", "params"} <= set(exps)
    tables = {name: run(["git", "show", f"{exps[name]['rev']}:reports/tables.md"], project)
              for name in ("code", "params")}
    assert "(queued code)" in tables["code"] and "(queued code)" not in tables["params"]
    assert "(queued code)" not in (project / "reports" / "tables.md").read_text()
    params = {name: exps[name]["data"]["params"]["params.yaml"]["data"]["deploy"]["max_points"]
              for name in ("code", "params")}
    assert params["params"] == 4321 and params["code"] != 4321
    assert tables["params"] != tables["code"].replace(" (queued code)", "")  # its header names its params hash


def test_changing_the_episode_count_reruns_only_simulate(study_copy):
    set_params(study_copy, lambda p: p["simulate"].update(episodes=5))
    out = run(["dvc", "repro", "simulate@cloth"], study_copy)
    assert stages_run(out) == {"simulate@cloth"}  # not assets, nor the other garment's
    assert len(list(read_episodes(study_copy / "data" / "simulate" / "cloth"))) == 5


def test_changing_a_camera_parameter_reruns_fuse_and_not_simulate(study_copy):
    set_params(study_copy, lambda p: p["fuse"].update(cameras=2))
    (study_copy / "reports" / "figures" / "fuse_cloth.png").unlink()
    out = run(["dvc", "repro", "fuse@cloth"], study_copy)
    assert stages_run(out) == {"fuse@cloth"}
    obs = list(read_observations(study_copy / "data" / "fuse" / "cloth"))
    assert obs and all(o.cameras.shape[0] == 2 for o in obs)
    assert (study_copy / "reports" / "figures" / "fuse_cloth.png").stat().st_size > 0


def _out_of_date(project) -> set[str]:
    """The stages `dvc status` says are out of date (changed deps, params or outs)."""
    status = run(["dvc", "status"], project)
    return {line[:-1] for line in status.splitlines() if line.endswith(":") and not line.startswith("\t")}


# The change tests below run the stages a change reaches first (the train stages, or evaluate), assert the
# exact set that ran, and read the rest of what follows from `dvc status`: a stage whose params a change
# touches is out of date before anything runs, one downstream of a new output once it exists.
DOWNSTREAM = {"evaluate@cloth", "plan@cloth", "deploy", "report"}


def test_changing_the_ddm_learning_rate_retrains_only_the_ddms(study_copy):
    set_params(study_copy, lambda p: p["ddm"].update(lr=5e-4))
    ddms = {f"train_ddm@{g}-{v}" for g in GARMENTS for v in ("diffusion", "regression")}
    assert _out_of_date(study_copy) == ddms | {"deploy", "report"}  # deploy and the report read the ddm section
    ran = stages_run(run(["dvc", "repro", "evaluate@cloth"], study_copy))
    assert ran == {"train_ddm@cloth-diffusion", "train_ddm@cloth-regression", "evaluate@cloth"}
    # headline@cloth reads evaluate@cloth's new metric files.
    assert _out_of_date(study_copy) == (ddms - ran) | (DOWNSTREAM - ran) | {"headline@cloth"}


def test_an_inference_knob_reruns_only_evaluation_planning_and_what_follows(study_copy):
    out = run(["dvc", "exp", "run", "-S", "ddm.commit=1", "evaluate@cloth"], study_copy)
    assert stages_run(out) == {"evaluate@cloth"}
    assert _out_of_date(study_copy) == {"evaluate@long-sleeve", "plan@cloth", "plan@long-sleeve", "headline@cloth",
                                        "deploy", "report"}


def test_a_diffusion_recipe_change_retrains_no_regression_dpm(study_copy):
    out = run(["dvc", "exp", "run", "-S", "dpm.diffusion.schedule=cosine", "train_dpm@cloth-diffusion"], study_copy)
    assert stages_run(out) == {"train_dpm@cloth-diffusion"}
    # The other garment's diffusion DPM, and what reads the new model: the garment's dynamics models (they
    # train on its estimates, kinds/perceived.py), evaluation and what follows; no regression DPM, no template fit.
    dynamics = {"train_ddm@cloth-diffusion", "train_ddm@cloth-regression", "train_gnn@cloth"}
    assert _out_of_date(study_copy) == {"train_dpm@long-sleeve-diffusion", *dynamics, *DOWNSTREAM}


def test_metrics_are_study_numbers_without_timings_or_strings(finished_study):
    project = finished_study.root
    shown = json.JSONDecoder().raw_decode(run(["dvc", "metrics", "show", "--json"], project))[0]
    files = {f: v["data"] for rev in shown.values() for f, v in rev["data"].items()}
    assert files and not any(f.startswith("reports/timings") for f in files)

    def leaves(x, key=""):
        if isinstance(x, dict):
            for k, v in x.items():
                yield from leaves(v, k)
        elif isinstance(x, list):
            for v in x:
                yield from leaves(v, key)
        else:
            yield key, x

    for f, data in files.items():
        for key, value in leaves(data):
            assert not isinstance(value, str), (f, key, value)
            assert "wall" not in key and not key.endswith("_s"), (f, key)
