"""The plan stage of one garment: closed-loop trials fanned out through the flow helper, then the
paper's manipulation tables (2: task x occlusion; 3: dynamics x perception variants), the
embodiment and uncertainty-aware runs, success against the EMD threshold and EMD curves.

Writes <metrics_dir>/plan.json (DVC metrics), <plots_dir>/plan_emd.csv (every trial),
plan_emd_mean.csv (mean per system variant), plan_threshold.csv, plan_trials.json and
plan_example.npz (the states of one trial of the main system, for the report's image strip).
"""
from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .. import flows, seeds
from ..data.npz import write_json, write_npz, write_text
from ..metrics import paired_difference
from ..registry import DYNAMICS_ROLES, dynamics_models, perception_models
from .planner import TABLE_TOP_M, planner_config
from .trials import TrialSpec, run_trial

PERCEPTION = ("dpm", "transformer")  # roles (registry.py): the paper's Table 3 variants
DYNAMICS = DYNAMICS_ROLES
MAIN = ("ddm", "dpm", "gripper", 0.0)  # the paper's system: DDM + DPM on a gripper
STOPS = ("estimate", "stall", "budget")  # why a trial ended (trials.trial_stop)
WALK_AWAY_SHARE = 0.2  # a trial walked away: it ended farther from its goal than its best by > 20% of the threshold


def trial_specs(pp, garment: str) -> list[TrialSpec]:
    """Every trial of the stage, without duplicates (the main system's fold trials serve every table)."""
    tasks = pp.tasks.get(garment)
    if not tasks:
        raise ValueError(f"plan.tasks has no entry for garment {garment!r} (has: {sorted(pp.tasks)})")
    fold = pp.fold_task.get(garment)
    if fold is None:
        raise ValueError(f"plan.fold_task has no entry for garment {garment!r} (has: {sorted(pp.fold_task)})")
    occ = lambda i: pp.occlusions[i % len(pp.occlusions)]  # noqa: E731 (trial i's occlusion setting)
    specs = [TrialSpec(t, i, occ(i), "ddm", "dpm") for t in tasks for i in range(pp.trials)]
    fold_runs = [(i, occ(i)) for i in range(pp.variant_trials)]
    for dyn in DYNAMICS:
        for per in PERCEPTION:
            specs += [TrialSpec(fold, i, o, dyn, per) for i, o in fold_runs]
    specs += [TrialSpec(fold, i, o, "ddm", "dpm", "hand") for i, o in fold_runs]
    if pp.uncertainty_weight > 0:
        specs += [TrialSpec(fold, i, o, "ddm", "dpm", spread_weight=pp.uncertainty_weight) for i, o in fold_runs]
    return list(dict.fromkeys(specs))


def example_spec(pp, garment: str) -> TrialSpec:
    """The trial whose states the stage records: the main system's first trial of the first task."""
    return TrialSpec(pp.tasks[garment][0], 0, pp.occlusions[0], *MAIN[:2])


@dataclass(frozen=True)
class PlanJob:
    params: object
    garment: str
    template_path: str
    models_dir: str
    specs: tuple
    example: TrialSpec | None = None  # the trial whose states are recorded


def plan_models(garment: str) -> tuple[dict, dict]:
    """The perception and dynamics models the trials use (registry.ModelRef), by role."""
    return perception_models(garment, PERCEPTION), dynamics_models(garment, DYNAMICS)


_MODELS: dict = {}


def _model(models_dir: str, ref, template):
    from ..train.saved import load_predictor

    key = (models_dir, ref.folder)
    if key not in _MODELS:
        _MODELS[key] = load_predictor(Path(models_dir) / ref.folder, template)
    return _MODELS[key]


def run_plan_job(job: PlanJob) -> list[dict]:
    """Run a batch of trials in one worker (models loaded once per process)."""
    from ..assets import load_template
    from ..models.rollouts import LearnedDynamics

    torch.set_num_threads(1)
    params, g = job.params, job.garment
    template = load_template(job.template_path)
    per, dyn = plan_models(g)
    out = []
    for spec in job.specs:
        perception = _model(job.models_dir, per[spec.perception], template)
        predictor = _model(job.models_dir, dyn[spec.dynamics], template)
        samples = params.plan.uncertainty_samples if spec.spread_weight > 0 else 1
        dynamics = LearnedDynamics(predictor, samples, params.ddm.commit, params.seed,
                                   sample_steps=params.plan.sample_steps)
        t0 = time.time()
        r = run_trial(spec, g, template, params, perception, dynamics,
                      planner_config(params.plan, params.simulate, spread_weight=spec.spread_weight,
                                     floor_m=TABLE_TOP_M), record=spec == job.example)
        out.append({**r, "wall_s": time.time() - t0})
    return out


def walked_away(r: dict, pp) -> bool:
    """Whether trial r ended farther from its goal than the best it reached by more than WALK_AWAY_SHARE of the
    success threshold (the issue-40 case of a planner that drifts off a reached goal)."""
    return r["walked_away_mm"] > WALK_AWAY_SHARE * pp.success_emd_mm


def _rate(rows: list[dict], pp) -> dict:
    """A cell of trials: successes, mean final EMD, how many ended for each reason (STOPS), the mean number of
    actions taken and how many walked away."""
    n = len(rows)
    k = sum(r["success"] for r in rows)
    return {"success": k, "trials": n, "rate": k / n if n else None,
            "final_emd_mm": float(np.mean([r["final_emd_mm"] for r in rows])) if n else None,
            "stops": {s: sum(r["stop"] == s for r in rows) for s in STOPS},
            "mean_steps": float(np.mean([r["steps"] for r in rows])) if n else None,
            "walked_away": sum(walked_away(r, pp) for r in rows)}


def _differences(pairs: dict[str, tuple[list, list, str]], value: str, seed: int) -> dict:
    """name: (trials a, trials b, bootstrap stream) -> the mean of `value` over a minus over b, paired by trial
    index (the variants of a trial index start from the same state), with a bootstrap 95% interval
    (metrics.paired_difference on seeds.bootstrap(seed, stream)); names without common trials are left out."""
    out = {}
    for name, (a, b, stream) in pairs.items():
        x, y = ({r["index"]: float(r[value]) for r in rows} for rows in (a, b))
        both = sorted(set(x) & set(y))
        if both:
            out[name] = paired_difference([x[i] for i in both], [y[i] for i in both], seeds.bootstrap(seed, stream))
    return out


def tables(pp, garment: str, results: list[dict], seed: int) -> dict:
    """The manipulation tables from trial results (seed: the study's, for the bootstrap intervals)."""
    key = lambda r: (r["dynamics"], r["perception"], r["embodiment"], r["spread_weight"])  # noqa: E731
    main = [r for r in results if key(r) == MAIN]
    fold = pp.fold_task[garment]
    n_var = pp.variant_trials
    first = lambda rows: [r for r in rows if r["index"] < n_var and r["task"] == fold]  # noqa: E731
    cycled = lambda r: r["occlusion"] == pp.occlusions[r["index"] % len(pp.occlusions)]  # noqa: E731
    cells = [r for r in main if r["index"] < pp.trials and cycled(r)]  # Table 2's own trials
    table2 = {t: {o: _rate([r for r in cells if r["task"] == t and r["occlusion"] == o], pp) for o in pp.occlusions}
              for t in pp.tasks[garment]}
    for t in table2:
        table2[t]["all"] = _rate([r for r in cells if r["task"] == t], pp)
    out = {"success_emd_mm": pp.success_emd_mm, "trials": len(results), "table2_task_occlusion": table2,
           "walked_away": {"trials": sum(walked_away(r, pp) for r in results), "of": len(results),
                           "share_of_threshold": WALK_AWAY_SHARE}}
    if n_var:
        fold_main = [r for r in first(main) if cycled(r)]
        variants = {f"{d}+{p}": fold_main if (d, p) == MAIN[:2] else
                    first([r for r in results if key(r) == (d, p, "gripper", 0.0)])
                    for d in DYNAMICS for p in PERCEPTION}
        others = {v: rows for v, rows in variants.items() if v != "ddm+dpm"}
        hand = first([r for r in results if key(r) == ("ddm", "dpm", "hand", 0.0)])
        out["table3_variants"] = {v: _rate(rows, pp) for v, rows in variants.items()}
        # Success: DDM + DPM minus the variant; final EMD (mm): the variant minus DDM + DPM (positive: it ends farther).
        out["table3_differences"] = _differences(
            {f"ddm+dpm_minus_{v}": (fold_main, rows, f"plan/{v}") for v, rows in others.items()}, "success", seed)
        out["embodiment"] = {"gripper": _rate(fold_main, pp), "hand": _rate(hand, pp)}
        pairs = {**{f"{v}_minus_ddm+dpm": (rows, fold_main) for v, rows in others.items()},
                 "hand_minus_gripper": (hand, fold_main)}
        if pp.uncertainty_weight > 0:
            aware = first([r for r in results if key(r) == ("ddm", "dpm", "gripper", pp.uncertainty_weight)])
            out["uncertainty_aware"] = {"off": _rate(fold_main, pp), "on": _rate(aware, pp)}
            pairs["aware_minus_plain"] = (aware, fold_main)
        out["final_emd_differences"] = _differences(
            {k: (a, b, f"plan/final_emd/{k}") for k, (a, b) in pairs.items()}, "final_emd_mm", seed)
    finals = np.array([r["final_emd_mm"] for r in cells])
    out["success_vs_threshold"] = {f"{t:g}mm": float(np.mean(finals < t)) if len(finals) else None
                                   for t in pp.thresholds_mm}
    return out


def _emd_csv(results: list[dict]) -> str:
    """Long-horizon EMD per executed step for every trial: step, then one column per trial."""
    names = [f"{r['task']}-{r['occlusion']}-{r['dynamics']}+{r['perception']}-{r['embodiment']}"
             f"{'-spread' if r['spread_weight'] else ''}-{r['index']}" for r in results]
    n = max(len(r["emd_per_step_mm"]) for r in results)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["step", *names])
    for t in range(n):
        w.writerow([t] + [f"{r['emd_per_step_mm'][t]:.4g}" if t < len(r["emd_per_step_mm"]) else ""
                          for r in results])
    return buf.getvalue()


def _emd_mean_csv(pp, garment: str, results: list[dict]) -> str:
    """Mean EMD per step of each system variant on the same fold trials (a stopped trial keeps its last value)."""
    groups: dict[str, list] = {}
    runs = {(i, pp.occlusions[i % len(pp.occlusions)]) for i in range(pp.variant_trials)}
    for r in results:
        if (r["embodiment"] == "gripper" and not r["spread_weight"] and r["task"] == pp.fold_task[garment]
                and (r["index"], r["occlusion"]) in runs):
            groups.setdefault(f"{r['dynamics']}+{r['perception']}", []).append(r["emd_per_step_mm"])
    if not groups:
        return "step\n"
    n = max(len(c) for rows in groups.values() for c in rows)
    pad = {k: np.array([c + [c[-1]] * (n - len(c)) for c in rows]).mean(axis=0) for k, rows in groups.items()}
    lines = ["step," + ",".join(pad)] + [f"{t}," + ",".join(f"{pad[k][t]:.4g}" for k in pad) for t in range(n)]
    return "\n".join(lines) + "\n"


def plan_garment(params, garment: str, template_path: Path, models_dir: Path, metrics_dir: Path,
                 plots_dir: Path) -> dict:
    """Run every trial of the garment and write plan.json and the curves; returns plan.json's content and,
    under "timings", the stage's wall time and the mean per trial (for reports/timings/, not the metrics)."""
    pp, c = params.plan, params.compute
    t0 = time.time()
    specs = trial_specs(pp, garment)
    example = example_spec(pp, garment)
    # Strided jobs: every job gets its share of each kind of trial (long folds, 4-sample runs), so the
    # workers finish together. Results do not depend on the split: each trial is seeded on its own.
    n_jobs = max(1, min(len(specs), 4 * c.workers))
    jobs = [PlanJob(params, garment, str(template_path), str(models_dir), tuple(specs[k::n_jobs]), example)
            for k in range(n_jobs)]
    results = [r for rows in flows.map_items(run_plan_job, jobs, workers=c.workers, dask_address=c.dask_address,
                                             retries=c.retries, desc=f"plan {garment}") for r in rows]
    records = [(r, r.pop("record")) for r in results if "record" in r]
    trial_s = [r.pop("wall_s") for r in results]  # timings go to reports/timings/, not the metrics or plots
    out = tables(pp, garment, results, params.seed)
    thr = ["threshold_mm,success_rate"] + [f"{t:g},{out['success_vs_threshold'][f'{t:g}mm']:.4g}"
                                           for t in pp.thresholds_mm]
    Path(metrics_dir).mkdir(parents=True, exist_ok=True)
    Path(plots_dir).mkdir(parents=True, exist_ok=True)
    write_json(Path(metrics_dir) / "plan.json", out)
    write_json(Path(plots_dir) / "plan_trials.json", results)
    write_text(Path(plots_dir) / "plan_emd.csv", _emd_csv(results))
    write_text(Path(plots_dir) / "plan_emd_mean.csv", _emd_mean_csv(pp, garment, results))
    write_text(Path(plots_dir) / "plan_threshold.csv", "\n".join(thr) + "\n")
    for r, rec in records:
        write_npz(Path(plots_dir) / "plan_example.npz",
                  {**rec, "task": np.array(r["task"]), "occlusion": np.array(r["occlusion"]),
                   "index": np.int64(r["index"]), "emd_per_step_mm": np.array(r["emd_per_step_mm"]),
                   "final_emd_mm": np.float64(r["final_emd_mm"]), "success": np.bool_(r["success"]),
                   "success_emd_mm": np.float64(pp.success_emd_mm)})
    return {**out, "timings": {"wall_s": time.time() - t0, "mean_trial_wall_s": float(np.mean(trial_s))}}


def summary(garment: str, r: dict) -> str:
    """The plan stage's one-line report of plan_garment's result."""
    cells = ", ".join(f"{t} {v['all']['success']}/{v['all']['trials']}" for t, v in r["table2_task_occlusion"].items())
    var = ("; variants " + ", ".join(f"{k} {v['success']}/{v['trials']}" for k, v in r["table3_variants"].items())
           if "table3_variants" in r else "")
    return f"plan {garment}: {r['trials']} trials; DDM+DPM success ({cells}){var}; {r['timings']['wall_s']:.1f} s"
