"""The evaluate stage of one garment: every trained model and baseline on the held-out data.

Writes <metrics_dir>/{perception,dynamics_gt,dynamics_perceived}.json (DVC metrics),
<plots_dir>/{dynamics_gt,dynamics_perceived}.csv (per-step curves, DVC plots),
<plots_dir>/edge_ratios.csv (per method, how many estimated edges fall in each fixed bin of length over rest
length: the report's distribution figure) and <plots_dir>/examples.npz (a few predictions for the report's
figures). Everything is computed before the first file is written, and each file is replaced atomically.
"""
from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np

from ..baselines.analytical import AnalyticalDynamics, start_crossings
from ..data.cases import case_arrays, make_cases
from ..data.episodes import read_episodes
from ..data.npz import write_json, write_npz, write_text
from ..data.observations import read_observations
from ..kinds.perceived import episode_estimates
from ..train.saved import load_predictor
from ..registry import dynamics_models, perception_models
from ..models.rollouts import LearnedDynamics, constant_velocity, no_motion
from .dynamics import dynamics_table
from .examples import dynamics_examples, perception_examples
from .perception import perception_table
from .projection import StrainProjection
from .plausibility import HISTOGRAM_BINS, histogram, plausibility, template_edge_ratios
from .scoring import METRICS

def _pick(items: list, max_items: int) -> list:
    """All items, or max_items of them evenly spaced (deterministic)."""
    if not max_items or len(items) <= max_items:
        return items
    return [items[i] for i in np.linspace(0, len(items) - 1, max_items).astype(int)]


def perceived_histories(dpm, observations, cases, seed: int, track_steps: int) -> np.ndarray:
    """DPM estimates (B, start+1, V, 3) of each case's first frames, from the fused episode observations
    (tracked from frame to frame with track_steps > 0: dpm.track_steps)."""
    return episode_estimates(dpm, observations, [c.episode for c in cases], cases[0].start + 1, seed, track_steps)


def _curves_csv(curves: dict) -> str:
    """Wide CSV: step, then <method>_<metric> and its _ci95 for every method and metric."""
    names = list(curves)
    horizon = len(next(iter(curves.values()))["mse_mm2"])
    cols = ["step"] + [f"{n}_{m}{s}" for n in names for m in METRICS for s in ("", "_ci95")]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for t in range(horizon):
        vals = [t + 1]
        for n in names:
            for m in METRICS:
                s = curves[n][m][t]
                vals += [f"{s['mean']:.6g}", "" if s["ci95"] is None else f"{s['ci95']:.6g}"]
        w.writerow(vals)
    return buf.getvalue()


def _histograms_csv(meshes: dict, template) -> str:
    """CSV of fixed bins (ratio_lo, ratio_hi) and, per name of meshes {name: (..., V, 3)}, how many of their
    edges' ratios fall in each bin (plausibility.histogram)."""
    counts = {name: histogram(template_edge_ratios(m, template)) for name, m in meshes.items()}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["ratio_lo", "ratio_hi", *counts])
    for k in range(len(HISTOGRAM_BINS) - 1):
        w.writerow([f"{HISTOGRAM_BINS[k]:.6g}", f"{HISTOGRAM_BINS[k + 1]:.6g}", *(int(c[k]) for c in counts.values())])
    return buf.getvalue()


def evaluate_garment(params, garment: str, template, sim_dir: Path, fuse_dir: Path, models_dir: Path,
                     metrics_dir: Path, plots_dir: Path, captures_dir: Path | None = None) -> dict:
    """Run the perception and both dynamics evaluations; write metrics and curves; return a summary."""
    ev, seed = params.evaluate, params.seed
    t0 = time.time()
    load = lambda ref: load_predictor(Path(models_dir) / ref.folder, template)  # noqa: E731
    # Every perception method of Table 1 and every learned dynamics method of Tables 4 and 5, by role.
    perception = {role: load(ref) for role, ref in perception_models(garment).items()}
    dynamics = {role: load(ref) for role, ref in dynamics_models(garment).items()}

    observations = list(read_observations(fuse_dir, split="test"))
    held_out = _pick([o for o in observations if o.source == "perception"], ev.max_items)
    if not held_out:
        raise ValueError(f"{fuse_dir}: no held-out perception observations (simulate.test_fraction = 0?)")
    captures = list(read_observations(captures_dir)) if captures_dir else None
    estimates: dict = {}
    project = StrainProjection(template, params.simulate.max_stretch, ev.projection_sweeps) \
        if ev.projection_sweeps else None
    percep = perception_table(perception, held_out, ev.emd_points, ev.samples, seed, captures,
                              estimates, reference="dpm", template=template, project=project)
    examples = perception_examples(held_out, estimates)

    history = max(p.history for p in dynamics.values())
    horizon = ev.horizon.get(garment)
    if horizon is None:
        raise ValueError(f"evaluate.horizon has no entry for garment {garment!r} (has: {sorted(ev.horizon)})")
    cases, horizon = make_cases(_pick(list(read_episodes(sim_dir, split="test")), ev.max_items), history, horizon)
    models = {name: LearnedDynamics(p, ev.samples, params.ddm.commit, seed)
              for name, p in dynamics.items()}
    analytical = AnalyticalDynamics(template, params.simulate, [c.episode.rigid_geometry[c.start] for c in cases])
    grasp, actions = case_arrays(cases)
    tables, curves = {}, {}
    gt_hist = np.stack([c.episode.positions[:c.start + 1] for c in cases])
    est_hist = perceived_histories(perception["dpm"], observations, cases, seed, params.dpm.track_steps)
    for key, hist in (("dynamics_gt", gt_hist), ("dynamics_perceived", est_hist)):
        rollouts = {name: model(hist, grasp, actions) for name, model in models.items()}
        if key == "dynamics_perceived":
            rollouts["analytical"] = analytical(hist, grasp, actions)
        rollouts["no_motion"] = no_motion(hist, grasp, actions)
        rollouts["constant_velocity"] = constant_velocity(hist, grasp, actions)
        tables[key], curves[key] = dynamics_table(rollouts, cases, ev.emd_points, seed, reference="ddm", name=key)
        examples.update(dynamics_examples(key, rollouts, cases, hist))
    # The analytical baseline drops self-collision for a start state with crossings (baselines/analytical.py).
    tables["dynamics_perceived"]["analytical_crossed_starts"] = {
        "crossed": sum(start_crossings(template, h[-1]) > 0 for h in est_hist), "cases": len(cases)}
    tables["dynamics_perceived"]["perceived_history_mse_mm2"] = float(np.mean(np.sum((est_hist - gt_hist) ** 2,
                                                                                      -1)) * 1e6)
    # The histories the dynamics models are handed, one item per case (its frames together).
    tables["dynamics_perceived"]["perceived_history_plausibility"] = plausibility(est_hist, template)
    ratio_hists = _histograms_csv({"truth": np.stack([o.positions for o in held_out]), **estimates,
                                   "dpm_perceived_history": est_hist}, template)

    metrics_dir, plots_dir = Path(metrics_dir), Path(plots_dir)
    metrics_dir.mkdir(parents=True, exist_ok=True)
    plots_dir.mkdir(parents=True, exist_ok=True)
    write_json(metrics_dir / "perception.json", percep)
    for key, table in tables.items():
        write_json(metrics_dir / f"{key}.json", table)
        write_text(plots_dir / f"{key}.csv", _curves_csv(curves[key]))
    write_text(plots_dir / "edge_ratios.csv", ratio_hists)
    write_npz(plots_dir / "examples.npz", examples)
    return {"perception": percep, **tables, "wall_s": time.time() - t0}


def summary(garment: str, r: dict) -> str:
    """The evaluate stage's one-line summary: every method's mean MSE per table, horizon, wall time."""
    def mse(table: str) -> str:
        return ", ".join(f"{k} {v['mse_mm2']['mean']:.0f}" for k, v in r[table]["methods"].items())

    return (f"evaluate {garment}: perception MSE mm^2 ({mse('perception')}); dynamics {r['dynamics_gt']['horizon']} "
            f"steps, GT input ({mse('dynamics_gt')}); perceived input ({mse('dynamics_perceived')}); "
            f"{r['wall_s']:.1f} s")
