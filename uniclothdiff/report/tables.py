"""reports/tables.md: the paper's Tables 1-5 in its layouts, our value next to the published one.

Every number in "ours" columns comes from the evaluate and plan stages' metric files (also DVC
metrics, so `dvc metrics diff` compares them across commits). The paper's columns are its printed
values with its own scale; a cell our run cannot fill says why.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

from ..metrics import wilson_interval as wilson
from . import paper

PERCEPTION_NAMES = {"garmentnets": "GarmentNets", "medor": "MEDOR", "template_fit": "Template fit (TRTM-style)",
                    "template_fit_projected": "Template fit, strain-projected",
                    "transformer": "Transformer (DPM w/o diffusion)",
                    "transformer_projected": "Transformer, strain-projected", "dpm": "**DPM**",
                    "dpm_mean": "DPM, mean of the samples", "dpm_projected": "DPM, strain-projected"}
DYNAMICS_NAMES = {"gnn": "GNN (AdaptiGraph-style)", "transformer": "Transformer (DDM w/o diffusion)",
                  "ddm": "**DDM**", "ddm_mean": "DDM, mean of the samples", "analytical": "Analytical simulator",
                  "no_motion": "No motion (reference)", "constant_velocity": "Constant velocity (reference)"}
VARIANT_NAMES = {"ddm+dpm": "**DDM + DPM**", "transformer+dpm": "Transformer + DPM", "gnn+dpm": "GNN + DPM",
                 "ddm+transformer": "DDM + Transformer", "transformer+transformer": "Transformer + Transformer",
                 "gnn+transformer": "GNN + Transformer"}
OCCLUSIONS = {"self": "Self", "external": "Ext.", "combined": "Comb."}
NOT_IN_PAPER = "—"
NO_CAPTURES = "real-world captures: not ingested (`uniclothdiff ingest`, then `evaluate --captures`; README)."
GNN_TRIALS = ("the default study runs the GNN only in the fold trials of Table 3 (plan.variant_trials), "
              "with occlusion types in turn.")
NO_VARIANTS = "plan.variant_trials = 0: the variant trials were not run."


def md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def number(x: float) -> str:
    """Three significant figures, without exponents for the sizes the tables hold."""
    if x is None or not math.isfinite(x):
        return "n/a"
    a = abs(x)
    digits = 0 if a >= 100 else 1 if a >= 10 else 2 if a >= 1 else 3
    return f"{x:.{digits}f}"


def ours(s: dict | None) -> str:
    """A metric summary {mean, ci95, n} as 'mean ± ci'."""
    if not s or s.get("mean") is None:
        return "n/a"
    ci = s.get("ci95")
    return f"{number(s['mean'])} ± {number(ci)}" if ci is not None else f"{number(s['mean'])} (n = {s.get('n', 1)})"


def interval(stat: dict | None, key: str) -> str:
    """A paired statistic {key, ci95_lo, ci95_hi, n} as 'value [lo, hi]' (its bootstrap 95% interval)."""
    if not stat or stat.get(key) is None:
        return "n/a"
    if stat.get("ci95_lo") is None:
        return f"{number(stat[key])} (n = {stat.get('n', 1)})"
    return f"{number(stat[key])} [{number(stat['ci95_lo'])}, {number(stat['ci95_hi'])}]"


def published(v: tuple | None) -> str:
    return NOT_IN_PAPER if v is None else f"{v[0]:g} ± {v[1]:g}"


def rate(cell: dict | None) -> str:
    """Successes / trials with the Wilson 95% interval of the rate."""
    if not cell or not cell.get("trials"):
        return "no trials"
    k, n = cell["success"], cell["trials"]
    lo, hi = wilson(k, n)
    return f"{k}/{n} [{lo:.0%}, {hi:.0%}]"


class Notes:
    """Numbered footnotes for cells the run cannot fill."""

    def __init__(self):
        self.items: list[str] = []

    def __call__(self, text: str) -> str:
        if text not in self.items:
            self.items.append(text)
        return f"[{self.items.index(text) + 1}]"

    def markdown(self) -> str:
        return "\n".join(f"[{k + 1}] {t}  " for k, t in enumerate(self.items))


TRUTH_NAME = "Ground truth (reference)"
NO_PLAUSIBILITY = ("the evaluate stage that wrote these metrics measured no plausibility (`dvc repro evaluate` "
                   "with the current code).")


def plausible_range(results: dict) -> tuple[float, float] | None:
    """The range of edge length over rest length that evaluate counted as plausible, from its metrics (None
    where they measured no plausibility)."""
    return next((tuple(r.perception["plausibility"]["truth"]["edge_range"]) for r in results.values()
                 if "truth" in r.perception.get("plausibility", {})), None)


def edge_range(results: dict) -> str:
    """plausible_range as '[0.5, 1.25]'."""
    band = plausible_range(results)
    return "[{:g}, {:g}]".format(*band) if band else "the plausible range"


def plausible(p: dict | None, notes: Notes) -> list[str]:
    """A plausibility block as two cells: the share of edges outside the range (mean ± 95% CI over items, %)
    and the self-intersecting items with the Wilson 95% interval of their share."""
    if not p:
        return [f"not measured {notes(NO_PLAUSIBILITY)}"] * 2
    return [ours(p["edges_outside_pct"]), crossed(p)]


def crossed(p: dict) -> str:
    """A plausibility block's self-intersecting items / items with the Wilson 95% interval of their share."""
    x = p["self_intersecting"]
    return rate({"success": x["count"], "trials": x["of"]})


def table1(results: dict, notes: Notes) -> str:
    """State estimation: simulation MSE / CD / EMD and real-world CD / EMD per garment and method, and whether
    each method's estimates are possible states: the share of their edges outside the plausible range of their
    rest length and how many self-intersect (the truth a reference row)."""
    s = paper.TABLE1_SCALE
    header = ["Garment", "Method", "MSE mm²", f"paper MSE {s}", "CD mm", f"paper CD {s}", "EMD mm",
              f"paper EMD {s}", "real CD mm", f"paper real CD {s}", "real EMD mm", f"paper real EMD {s}",
              f"edges outside {edge_range(results)} of rest %", "self-intersecting [95% CI]"]
    rows = []
    for g, r in results.items():
        pub = paper.TABLE1.get(g, {})
        methods, skipped = r.perception["methods"], paper.NOT_REPRODUCED
        real = r.perception.get("real_world")
        plaus = r.perception.get("plausibility")
        for name in PERCEPTION_NAMES:
            if name not in methods and name not in pub:
                continue
            p = pub.get(name, {})
            if name in methods:
                m = methods[name]
                sim = [ours(m["mse_mm2"]), ours(m["cd_mm"]), ours(m["emd_mm"])]
                if isinstance(real, dict) and name in real:
                    rw = [ours(real[name]["cd_mm"]), ours(real[name]["emd_mm"])]
                else:
                    rw = [f"not measured {notes(NO_CAPTURES)}"] * 2
                shape = plausible((plaus or {}).get(name), notes)
            else:
                why = skipped.get(name, "not part of this study")
                cell = f"not reproduced {notes(f'{PERCEPTION_NAMES[name]}: {why}.')}"
                sim, rw, shape = [cell] * 3, [cell] * 2, [cell] * 2
            rows.append([g, PERCEPTION_NAMES[name], sim[0], published(p.get("mse")), sim[1], published(p.get("cd")),
                         sim[2], published(p.get("emd")), rw[0], published(p.get("real_cd")), rw[1],
                         published(p.get("real_emd")), *shape])
        if plaus and "truth" in plaus:  # the simulator's states: 0% and none, or the metric is wrong
            rows.append([g, TRUTH_NAME, *[NOT_IN_PAPER] * 10, *plausible(plaus["truth"], notes)])
    return md_table(header, rows)


def _dynamics_table(results: dict, key: str, pub_table: dict) -> str:
    sc = paper.DYNAMICS_SCALE
    header = ["Garment", "Method", "MSE mm²", f"paper MSE {sc['mse']}", "CD mm", f"paper CD {sc['cd']}", "EMD mm",
              f"paper EMD {sc['emd']}", "final-step MSE mm²"]
    rows = []
    for g, r in results.items():
        methods, pub = r.dynamics[key]["methods"], pub_table.get(g, {})
        for name in DYNAMICS_NAMES:
            if name not in methods:
                continue
            m, p = methods[name], pub.get(name, {})
            rows.append([g, DYNAMICS_NAMES[name], ours(m["mse_mm2"]), published(p.get("mse")), ours(m["cd_mm"]),
                         published(p.get("cd")), ours(m["emd_mm"]), published(p.get("emd")),
                         ours(m.get("final_step_mse_mm2"))])
    return md_table(header, rows)


def table4(results: dict) -> str:
    """Dynamics from ground-truth (simulator) states."""
    return _dynamics_table(results, "dynamics_gt", paper.TABLE4)


def table5(results: dict) -> str:
    """Dynamics from the DPM's estimates of the fused clouds."""
    return _dynamics_table(results, "dynamics_perceived", paper.TABLE5)


def dynamics_protocol(results: dict, key: str) -> str:
    parts = []
    for g, r in results.items():
        d = r.dynamics[key]
        parts.append(f"{g}: {d['episodes']} held-out episodes, {d['horizon']} actions from frame {d['start_frame']}")
    extra = ""
    if key == "dynamics_perceived":
        extra = "; the DPM history itself is " + ", ".join(
            f"{number(r.dynamics[key]['perceived_history_mse_mm2'])} mm² ({g})" for g, r in results.items()) + \
            " from the truth"
    text = "Mean over the rollout's steps, then mean ± 95% CI over episodes (" + "; ".join(parts) + extra + ")."
    more = history_plausibility(results) if key == "dynamics_perceived" else ""
    return f"{text} {more}" if more else text


def percent(s: dict) -> str:
    """A summary of percentages {mean, ci95, n} as 'mean ± ci%' (or 'mean% (n = 1)')."""
    cell = ours(s)
    if cell == "n/a":
        return cell
    return cell.replace(" (n =", "% (n =", 1) if "(n =" in cell else f"{cell}%"


def history_plausibility(results: dict) -> str:
    """Table 5's caption on the perceived histories the dynamics models are handed (one item per episode, its
    frames together): the share of their edges outside the plausible range (mean ± 95% CI over episodes) and
    the histories with a self-intersecting frame (Wilson 95% CI); '' where evaluate measured neither."""
    got = {g: r.dynamics["dynamics_perceived"].get("perceived_history_plausibility") for g, r in results.items()}
    got = {g: p for g, p in got.items() if p}
    if not got:
        return ""
    edges = ", ".join(f"{percent(p['edges_outside_pct'])} ({g})" for g, p in got.items())
    histories = ", ".join(f"{crossed(p)} ({g})" for g, p in got.items())
    lo, hi = next(iter(got.values()))["edge_range"]
    return (f"Plausibility of those histories: {edges} of their edges lie outside [{lo:g}, {hi:g}] of their rest "
            f"length (mean ± 95% CI over episodes), and {histories} of them have a self-intersecting frame.")


def table2(results: dict, notes: Notes) -> str:
    """Success by occlusion type: ours (simulated trials) next to the paper's real-world trials."""
    n = paper.TABLE2_TRIALS
    header = ["Garment", "Occlusion", "DDM + DPM (ours)", f"paper Ours /{n}", "GNN + DPM (ours, fold trials)",
              f"paper GNN /{n}"]
    rows = []
    for g, r in results.items():
        t2 = r.plan["table2_task_occlusion"]
        pub = paper.TABLE2.get(g)
        gnn = [t for t in r.plan_trials if t["dynamics"] == "gnn" and t["perception"] == "dpm"
               and t["embodiment"] == "gripper" and not t["spread_weight"]]
        for k, occ in enumerate(OCCLUSIONS):
            cells = [t2[task][occ] for task in t2 if occ in t2[task]]
            main = {"success": sum(c["success"] for c in cells), "trials": sum(c["trials"] for c in cells)}
            gr = [t for t in gnn if t["occlusion"] == occ]
            g_cell = {"success": sum(t["success"] for t in gr), "trials": len(gr)}
            rows.append([g, OCCLUSIONS[occ], rate(main), str(pub["ddm"][k]) if pub else NOT_IN_PAPER,
                         rate(g_cell) if gr else f"no trials {notes(GNN_TRIALS)}",
                         str(pub["gnn"][k]) if pub else NOT_IN_PAPER])
    return md_table(header, rows)


def stops(cell: dict) -> str:
    """How many trials of a cell ended for each reason (planning.trials.trial_stop), as 'estimate 2, stall 1'."""
    got = cell.get("stops")
    return (", ".join(f"{k} {n}" for k, n in got.items() if n) or "none") if got else "n/a"


def table2_tasks(results: dict) -> str:
    """Our per-task breakdown of Table 2 (the paper's trials are real-world and not split by task), with why the
    trials ended and how many walked away from a goal they had come closer to."""
    header = ["Garment", "Task", *OCCLUSIONS.values(), "all", "mean final EMD mm",
              "ended (why: trials)", "walked away"]
    rows = []
    for g, r in results.items():
        for task, cells in r.plan["table2_task_occlusion"].items():
            a = cells["all"]
            rows.append([g, task, *(rate(cells.get(o)) for o in OCCLUSIONS), rate(a), number(a["final_emd_mm"]),
                         stops(a), str(a["walked_away"]) if "walked_away" in a else "n/a"])
    return md_table(header, rows)


NO_FINAL_EMD = "the plan stage that wrote these metrics paired no final EMD (`dvc repro plan` with the current code)."


def final_emd_difference(plan: dict, name: str, notes: Notes) -> str:
    """The plan stage's paired final-EMD difference `name` (mm, bootstrap 95% interval), 'n/a' where it paired no
    trials, or a note where the metrics predate the measure."""
    diffs = plan.get("final_emd_differences")
    return f"not measured {notes(NO_FINAL_EMD)}" if diffs is None else interval(diffs.get(name), "difference")


def table3(results: dict, notes: Notes) -> str:
    """Success of each dynamics + perception variant on the fold task, the paper's system's success minus the
    variant's and the variant's final EMD minus the paper's system's (mm), both paired by trial (bootstrap 95%
    interval)."""
    header = ["Dynamics + Perception"]
    for g in results:
        header += [f"{g} (ours)", f"{g}: DDM + DPM minus this", f"{g}: final EMD mm, this minus DDM + DPM",
                   f"{g} paper /10"]
    rows = []
    for v, label in VARIANT_NAMES.items():
        row = [label]
        for g, r in results.items():
            t3 = r.plan.get("table3_variants")
            row.append(rate(t3.get(v)) if t3 else f"not run {notes(NO_VARIANTS)}")
            diff = r.plan.get("table3_differences", {}).get(f"ddm+dpm_minus_{v}")
            if v == "ddm+dpm":
                row += ["—", "—"]
            elif t3:
                row += [interval(diff, "difference"), final_emd_difference(r.plan, f"{v}_minus_ddm+dpm", notes)]
            else:
                row += ["not run", "not run"]
            pub = paper.TABLE3.get(g)
            row.append(str(pub[v]) if pub else NOT_IN_PAPER)
        rows.append(row)
    return md_table(header, rows)


RATIOS = [  # (label, table key, numerator, denominator)
    ("GNN / DDM, ground-truth input", "dynamics_gt", "gnn", "ddm"),
    ("Transformer / DDM, ground-truth input", "dynamics_gt", "transformer", "ddm"),
    ("GNN / DDM, perceived input", "dynamics_perceived", "gnn", "ddm"),
    ("Transformer / DDM, perceived input", "dynamics_perceived", "transformer", "ddm"),
    ("Transformer / DPM, state estimation", "perception", "transformer", "dpm"),
    ("Template fit / DPM, state estimation", "perception", "template_fit", "dpm"),
]
# Ours over ours, not a claim of the paper (reports/summary.md leaves them out): below 1, the strain projection
# of the estimates (evaluation/projection.py) lowered the error.
OPTION_RATIOS = [("DPM strain-projected / DPM, state estimation", "perception", "dpm_projected", "dpm"),
                 ("Transformer strain-projected / DPM, state estimation", "perception", "transformer_projected",
                  "dpm")]


PAPER_MSE = {"perception": paper.TABLE1, "dynamics_gt": paper.TABLE4, "dynamics_perceived": paper.TABLE5}


def our_ratio(r, key: str, a: str, b: str) -> dict | None:
    """evaluate's paired ratio {ratio, ci95_lo, ci95_hi, n} of mean MSE a / b in table `key` of garment
    results r (anything with .perception and .dynamics), or None where the run has no such table or ratio
    (reports/summary.md reads metrics that may lack a file; tables.md has them all)."""
    table = r.perception if key == "perception" else (r.dynamics or {}).get(key)
    return (table or {}).get("ratios", {}).get(f"{a}_over_{b}")


def paper_ratio(key: str, g: str, a: str, b: str) -> float | None:
    """The paper's MSE ratio a / b for garment g (its printed means), None where it lists either not."""
    pub = PAPER_MSE[key].get(g, {})
    return pub[a]["mse"][0] / pub[b]["mse"][0] if a in pub and b in pub else None


def ratios(results: dict) -> str:
    """MSE ratios: unitless, so ours and the paper's are directly comparable. Ours are ratios of mean MSE
    with the paired bootstrap 95% interval over held-out items (evaluate computes them)."""
    header = ["MSE ratio"]
    for g in results:
        header += [f"{g} (ours) [95% CI]", f"{g} paper"]
    rows = []
    for label, key, a, b in RATIOS + OPTION_RATIOS:
        row = [label]
        for g, r in results.items():
            their = paper_ratio(key, g, a, b)
            row += [interval(our_ratio(r, key, a, b), "ratio"), number(their) if their is not None else NOT_IN_PAPER]
        rows.append(row)
    return md_table(header, rows)


def uncertainty(results: dict) -> str:
    """Does the diffusion samples' spread flag the error? Spearman of per-vertex spread vs error."""
    header = ["Garment", "Model", "input", "samples", "mean spread mm", "Spearman (pooled)", "Spearman per item"]
    rows = []
    for g, r in results.items():
        blocks = [("DPM", "fused cloud", r.perception.get("uncertainty", {}).get("dpm"))]
        blocks += [("DDM", label, r.dynamics[k].get("uncertainty", {}).get("ddm"))
                   for k, label in (("dynamics_gt", "ground truth"), ("dynamics_perceived", "perceived"))]
        for model, inp, u in blocks:
            if u:
                rows.append([g, model, inp, str(u["samples"]), number(u["mean_spread_mm"]),
                             number(u["spearman_pooled"]), ours(u["spearman_per_item"])])
    return md_table(header, rows)


def planning_extras(results: dict, notes: Notes) -> str:
    """Gripper vs hand and uncertainty-aware planning (success, and the paired final-EMD difference in mm), success
    against the EMD threshold."""
    header = ["Garment", "gripper", "hand", "final EMD mm, hand minus gripper", "uncertainty-aware off",
              "uncertainty-aware on", "final EMD mm, aware minus plain"]
    rows = []
    for g, r in results.items():
        e, u = r.plan.get("embodiment", {}), r.plan.get("uncertainty_aware", {})
        rows.append([g, rate(e.get("gripper")), rate(e.get("hand")),
                     final_emd_difference(r.plan, "hand_minus_gripper", notes) if e else "not run",
                     rate(u.get("off")) if u else "not run", rate(u.get("on")) if u else "not run",
                     final_emd_difference(r.plan, "aware_minus_plain", notes) if u else "not run"])
    out = md_table(header, rows)
    thr = list(next(iter(results.values())).plan["success_vs_threshold"])
    rows = [[g, *(f"{r.plan['success_vs_threshold'].get(t, float('nan')):.0%}" for t in thr)]
            for g, r in results.items()]
    return out + "\n\nSuccess rate of the Table 2 trials against the EMD threshold:\n\n" + md_table(
        ["Garment", *[f"EMD < {t}" for t in thr]], rows)


def relink(text: str, folder: Path) -> str:
    """Relative links of a report copied one level down (reports/<name>/) that point at nothing the copy has
    (reports/README.md) are turned into links one level up, so that they still open."""
    def fix(m):
        target = m.group(1)
        return m.group(0) if (folder / target).exists() else f"](../{target})"
    return re.sub(r"\]\((?![a-z]+:|#|/|\.\./)([^)\s]+)\)", fix, text)
