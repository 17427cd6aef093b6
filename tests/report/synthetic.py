"""Synthetic stage outputs in the evaluate / plan / simulate / fuse formats, with known numbers."""
import csv
import io
import json
from pathlib import Path

import numpy as np

from helpers import tiny_params_dict
from uniclothdiff.assets import build_template, save_template
from uniclothdiff.config import parse_params
from uniclothdiff.data.npz import write_npz

OCC = ("self", "external", "combined")


def summary(mean, ci=None, n=4):
    return {"mean": mean, "ci95": ci, "n": n}


def row(mse, cd, emd):
    return {"mse_mm2": summary(*mse), "cd_mm": summary(*cd), "emd_mm": summary(*emd)}


def ratio(r, lo, hi, n=4):
    return {"ratio": r, "ci95_lo": lo, "ci95_hi": hi, "n": n}


def plausible(outside, ci, crossed, n=4):
    """An evaluate plausibility block (evaluation/plausibility.py): outside % ± ci, crossed of n items."""
    return {"edge_range": [0.5, 1.25], "edges_outside_pct": summary(outside, ci, n),
            "self_intersecting": {"count": crossed, "of": n, "pct": 100.0 * crossed / n, "ci95_lo_pct": 0.0,
                                  "ci95_hi_pct": 100.0},
            "edge_ratio_quantiles": {"q01": 0.1, "q05": 0.2, "q25": 0.5, "q50": 0.9, "q75": 1.3, "q95": 2.0,
                                     "q99": 2.5}}


def params(garments=("cloth",)):
    d = tiny_params_dict()
    d["garments"] = list(garments)
    for g in garments:  # another garment name (e.g. long-sleeve) is a square cloth like `cloth`
        d["assets"]["specs"].setdefault(g, d["assets"]["specs"]["cloth"])
    return parse_params(d)


def _json(path: Path, obj):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def _csv(path: Path, header, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(buf.getvalue())


def write_garment(root: Path, p, g: str, rng: np.random.Generator):
    """Every input the report reads for garment g, under root/reports and root/data."""
    rep, data = root / "reports", root / "data"
    t = build_template(g, p.assets.specs[g], p.assets.n_patches, p.assets.density_kg_m3, p.assets.thickness_m, 0)
    (data / "assets").mkdir(parents=True, exist_ok=True)
    save_template(t, data / "assets" / f"{g}.npz")
    V = t.n_vertices
    _json(data / "simulate" / g / "manifest.json", {"counts": {"episodes": 12, "perception_states": 5,
                                                               "transitions": 40, "test_episodes": 3}})
    _json(data / "fuse" / g / "manifest.json", {"counts": {"observations": 30}})
    for name in ("train_dpm-{g}-diffusion", "train_dpm-{g}-regression", "train_ddm-{g}-diffusion",
                 "train_ddm-{g}-regression", "train_gnn-{g}", "train_template_fit-{g}"):
        _json(rep / "metrics" / f"{name.format(g=g)}.json", {"train_items": 17, "steps": 4})
    m = rep / "metrics" / g
    _json(m / "perception.json", {
        "methods": {"dpm": row((1234.5, 100.25), (12.0, 1.5), (20.0, 2.0)),
                    "transformer": row((2469.0, 200.0), (14.0, 1.0), (25.0, 3.0)),
                    "template_fit": row((3000.0, 300.0), (15.0, 1.0), (30.0, 3.0))},
        "uncertainty": {"dpm": {"samples": 4, "mean_spread_mm": 30.0, "spearman_pooled": 0.41,
                                "spearman_per_item": summary(0.45, 0.05), "sample_mean_mse_mm2": 1000.0}},
        "ratios": {"transformer_over_dpm": ratio(2.0, 1.5, 2.6), "template_fit_over_dpm": ratio(2.43, 1.9, 3.1)},
        "plausibility": {"truth": plausible(0.0, 0.0, 0), "dpm": plausible(28.5, 3.25, 4),
                         "transformer": plausible(30.0, 2.0, 3), "template_fit": plausible(4.0, None, 1)},
        "test_items": 4})
    for key, base in (("dynamics_gt", 100.0), ("dynamics_perceived", 300.0)):
        methods = {"ddm": base, "transformer": 2 * base, "gnn": 3 * base, "no_motion": 5 * base}
        if key == "dynamics_perceived":
            methods["analytical"] = 4 * base
        _json(m / f"{key}.json", {
            "methods": {k: {**row((v, v / 10), (v / 100, 1.0), (v / 50, 1.0)),
                            "final_step_mse_mm2": summary(2 * v, 1.0)} for k, v in methods.items()},
            "uncertainty": {"ddm": {"samples": 4, "mean_spread_mm": 5.0, "spearman_pooled": 0.5,
                                    "spearman_per_item": summary(0.5, 0.1), "sample_mean_mse_mm2": base}},
            "ratios": {f"{k}_over_ddm": ratio(v / base, 0.8 * v / base, 1.3 * v / base, 3)
                       for k, v in methods.items() if k != "ddm"},
            "episodes": 3, "horizon": 2, "start_frame": 1, "perceived_history_mse_mm2": 777.0,
            **({"perceived_history_plausibility": plausible(26.0, 1.5, 2, 3)} if key == "dynamics_perceived" else {})})
        header = ["step"] + [f"{k}_{mm}{s}" for k in methods for mm in ("mse_mm2", "cd_mm", "emd_mm")
                             for s in ("", "_ci95")]
        _csv(rep / "plots" / g / f"{key}.csv", header,
             [[s] + [v * s if c % 2 == 0 else v / 10 for v in methods.values() for c in range(6)] for s in (1, 2)])
    bins = np.logspace(-2.0, 1.0, 61)  # evaluate's fixed bins (plausibility.HISTOGRAM_BINS)
    centre = np.sqrt(bins[:-1] * bins[1:])
    hist = {"truth": np.exp(-(np.log(centre) / 0.05) ** 2), "dpm": np.exp(-(np.log(centre) / 0.8) ** 2),
            "transformer": np.exp(-(np.log(centre) / 0.7) ** 2), "template_fit": np.exp(-(np.log(centre) / 0.2) ** 2),
            "dpm_perceived_history": np.exp(-(np.log(centre) / 0.9) ** 2)}
    _csv(rep / "plots" / g / "edge_ratios.csv", ["ratio_lo", "ratio_hi", *hist],
         [[bins[k], bins[k + 1], *(int(round(1000 * h[k])) for h in hist.values())] for k in range(len(centre))])
    cell = lambda k, n: {"success": k, "trials": n, "rate": k / n, "final_emd_mm": 40.0,  # noqa: E731
                         "stops": {"estimate": k, "stall": n - k, "budget": 0}, "mean_steps": 2.0,
                         "walked_away": n - k}
    trials = [{"task": "pull", "index": i, "occlusion": OCC[i % 3], "dynamics": d, "perception": "dpm",
               "embodiment": "gripper", "spread_weight": 0.0, "success": i % 2 == 0, "final_emd_mm": 40.0,
               "emd_per_step_mm": [90.0, 60.0, 40.0]} for d in ("ddm", "gnn") for i in range(3)]
    _json(m / "plan.json", {
        "success_emd_mm": 45.0, "trials": len(trials),
        "table2_task_occlusion": {"pull": {"self": cell(3, 4), "external": cell(1, 3), "combined": cell(0, 3),
                                           "all": cell(4, 10)}},
        "table3_variants": {v: cell(1, 2) for v in ("ddm+dpm", "transformer+dpm", "gnn+dpm", "ddm+transformer",
                                                    "transformer+transformer", "gnn+transformer")},
        "table3_differences": {"ddm+dpm_minus_gnn+dpm": {"difference": 0.5, "ci95_lo": 0.0, "ci95_hi": 1.0, "n": 2},
                               "ddm+dpm_minus_transformer+dpm": {"difference": 0.0, "ci95_lo": None,
                                                                 "ci95_hi": None, "n": 1}},
        "final_emd_differences": {"gnn+dpm_minus_ddm+dpm": {"difference": 20.1, "ci95_lo": 4.9, "ci95_hi": 40.0,
                                                            "n": 2},
                                  "transformer+dpm_minus_ddm+dpm": {"difference": -3.0, "ci95_lo": None,
                                                                    "ci95_hi": None, "n": 1},
                                  "hand_minus_gripper": {"difference": 0.0, "ci95_lo": -1.5, "ci95_hi": 2.5, "n": 2},
                                  "aware_minus_plain": {"difference": -7.25, "ci95_lo": -12.0, "ci95_hi": -1.0,
                                                        "n": 2}},
        "walked_away": {"trials": 1, "of": 6, "share_of_threshold": 0.2},
        "embodiment": {"gripper": cell(1, 2), "hand": cell(0, 2)},
        "uncertainty_aware": {"off": cell(1, 2), "on": cell(2, 2)},
        "success_vs_threshold": {"10mm": 0.0, "45mm": 0.4}})
    _json(rep / "plots" / g / "plan_trials.json", trials)
    _csv(rep / "plots" / g / "plan_emd_mean.csv", ["step", "ddm+dpm", "gnn+dpm"],
         [[0, 90, 90], [1, 60, 70], [2, 40, 65]])
    _csv(rep / "plots" / g / "plan_threshold.csv", ["threshold_mm", "success_rate"], [[10, 0.0], [45, 0.4]])
    truth = t.vertices[None] + rng.normal(0, 0.01, (3, V, 3)).astype(np.float32)
    ex = {"perception_points": rng.uniform(-0.1, 0.1, (2, 64, 3)).astype(np.float32),
          "perception_truth": truth[:2], "perception_occlusion": np.array(["self", "external"]),
          "perception_methods": np.array(["dpm", "transformer", "template_fit"])}
    for k in ("dpm", "transformer", "template_fit"):
        ex[f"perception_{k}"] = truth[:2] + 0.005
    for key in ("dynamics_gt", "dynamics_perceived"):
        names = ["ddm", "transformer", "gnn", "no_motion"] + (["analytical"] if key == "dynamics_perceived" else [])
        ex.update({f"{key}_history": truth[:2], f"{key}_truth": truth[:2], f"{key}_steps": np.array([1, 2]),
                   f"{key}_episode": np.int64(7), f"{key}_grasp": np.array([0, 0]), f"{key}_methods": np.array(names)})
        for k in names:
            ex[f"{key}_{k}"] = truth[:2] + rng.normal(0, 0.003, (2, V, 3)).astype(np.float32)
    write_npz(rep / "plots" / g / "examples.npz", ex)
    write_npz(rep / "plots" / g / "plan_example.npz", {
        "goal": truth[2], "states": truth, "estimates": truth[:2], "grasp": np.array([0]),
        "actions": np.array([[0.02, 0.0, 0.01]], np.float32), "task": np.array("pull"),
        "occlusion": np.array("self"), "index": np.int64(0), "emd_per_step_mm": np.array([90.0, 40.0]),
        "final_emd_mm": np.float64(41.0), "success": np.bool_(True), "success_emd_mm": np.float64(45.0)})
    return t


def write_study(root: Path, garments=("cloth",)):
    """A whole synthetic study; returns its params."""
    p = params(garments)
    rng = np.random.default_rng(0)
    for g in garments:
        write_garment(root, p, g, rng)
    return p
