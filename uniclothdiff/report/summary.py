"""reports/summary.md: the paper's headline claims, ours next to the published values, one short table per garment.

The README links this file instead of quoting figures that change with every run. Every cell comes from the
evaluate and plan stages' metric files (reports/metrics/<garment>/{perception,dynamics_gt,dynamics_perceived,
plan}.json), through the same helpers as tables.md, so the two never disagree:
- the MSE ratios of tables.RATIOS (baseline over ours: above 1 is the paper's ordering), with evaluate's
  paired bootstrap 95% interval over held-out items;
- the fold task's success of DDM + DPM, GNN + DPM and Transformer + DPM (Wilson 95% interval), and DDM + DPM
  minus each baseline system, paired by trial (plan's bootstrap interval).
A claim holds where its interval excludes the tie (1 for a ratio, 0 for a difference). A metric the files
lack is "n/a" with the file or key it would come from: the summary reads metrics only, so it also runs on a
published profile's folder (reports/repro/, profile.py) without the data it was made from:

    python -m uniclothdiff.report.summary reports/repro
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from ..data.npz import write_json, write_text
from . import paper, tables

SUMMARY = "summary.md"
FILES = {"perception": "perception.json", "dynamics_gt": "dynamics_gt.json",
         "dynamics_perceived": "dynamics_perceived.json", "plan": "plan.json"}
FOLD = "ddm+dpm"  # the paper's system; every difference is its success minus a baseline system's
BASELINE_SYSTEMS = ("gnn+dpm", "transformer+dpm")
HEADER = ["Claim (paper's ordering)", "ours [95% CI]", "paired n", "paper", "verdict"]


@dataclass
class GarmentMetrics:
    """The metric files of one garment that the summary reads; a missing file is None."""

    perception: dict | None = None
    dynamics: dict = field(default_factory=dict)  # dynamics_gt | dynamics_perceived -> table (or None)
    plan: dict | None = None


def _read(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def read_metrics(reports: Path, garments: list[str] | None = None) -> dict[str, GarmentMetrics]:
    """Every garment's metrics under reports/metrics/<garment>/; garments default to the folders there
    (sorted: a published profile's folder does not hold the params that listed them)."""
    root = Path(reports) / "metrics"
    if garments is None:
        garments = sorted(p.name for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    out = {}
    for g in garments:
        d = {k: _read(root / g / f) for k, f in FILES.items()}
        out[g] = GarmentMetrics(d["perception"], {k: d[k] for k in ("dynamics_gt", "dynamics_perceived")},
                                d["plan"])
    return out


def _table(r, key: str) -> dict | None:
    return r.perception if key == "perception" else r.plan if key == "plan" else (r.dynamics or {}).get(key)


def missing(r, g: str, key: str, what: str) -> str:
    """Why a cell is n/a: the file is absent, or it lacks the entry."""
    if _table(r, key) is None:
        return f"n/a: no metrics/{g}/{FILES[key]}"
    return f"n/a: {FILES[key]} has no {what}"


def verdict(stat: dict, tie: float) -> str:
    """Does the interval exclude the tie? Higher than the tie is the paper's ordering."""
    lo, hi = stat.get("ci95_lo"), stat.get("ci95_hi")
    if lo is None or hi is None:
        return "no interval (n = 1)"
    if lo > tie:
        return "holds"
    if hi < tie:
        return "reversed"
    return f"not resolved (CI includes {tie:g})"


def ratio_rows(g: str, r) -> list[list[str]]:
    rows = []
    for label, key, a, b in tables.RATIOS:
        stat = tables.our_ratio(r, key, a, b)
        their = tables.paper_ratio(key, g, a, b)
        pub = tables.number(their) if their is not None else tables.NOT_IN_PAPER
        if stat is None:
            rows.append([label, "n/a", "", pub, missing(r, g, key, f"ratio {a}_over_{b}")])
        else:
            rows.append([label, tables.interval(stat, "ratio"), str(stat.get("n", "")), pub, verdict(stat, 1.0)])
    return rows


def fold_rows(g: str, r) -> list[list[str]]:
    """Fold success of the paper's system and the baseline systems, then the paired differences."""
    plan = r.plan or {}
    variants, diffs = plan.get("table3_variants") or {}, plan.get("table3_differences") or {}
    pub, n_pub = paper.TABLE3.get(g), paper.TABLE3_TRIALS
    rows = []
    for v in (FOLD, *BASELINE_SYSTEMS):
        label = f"{tables.VARIANT_NAMES[v].strip('*')} fold success"
        cell = variants.get(v)
        ours = tables.rate(cell) if cell else "n/a"
        why = "" if cell else missing(r, g, "plan", f"table3_variants.{v}")
        rows.append([label, ours, str(cell["trials"]) if cell else "", f"{pub[v]}/{n_pub}" if pub else
                     tables.NOT_IN_PAPER, why or "—"])
    for v in BASELINE_SYSTEMS:
        name = f"{FOLD}_minus_{v}"
        label = (f"{tables.VARIANT_NAMES[FOLD].strip('*')} minus {tables.VARIANT_NAMES[v]}, fold success "
                 "(paired by trial)")
        stat = diffs.get(name)
        their = tables.number((pub[FOLD] - pub[v]) / n_pub) if pub else tables.NOT_IN_PAPER
        if stat is None:
            rows.append([label, "n/a", "", their, missing(r, g, "plan", f"table3_differences.{name}")])
        else:
            rows.append([label, tables.interval(stat, "difference"), str(stat.get("n", "")), their,
                         verdict(stat, 0.0)])
    return rows


# The claims a headline file holds: tables.RATIOS under these keys, then the fold task, then the DPM's own
# errors and the dynamics' margin over no motion from perceived input (what a robot has).
RATIO_KEYS = {"dynamics_gt": "gt", "dynamics_perceived": "perceived", "perception": "perception"}
HEADLINE = "headline.json"


def _interval(stat: dict | None, value: str) -> dict:
    stat = stat or {}
    return {value: stat.get(value), "ci95_lo": stat.get("ci95_lo"), "ci95_hi": stat.get("ci95_hi")}


def headline(r) -> dict:
    """One garment's headline claims as numbers (the DVC metrics of the study: reports/metrics/<g>/headline.json):
    the summary's MSE ratios with their paired intervals, the fold task's successes and trials per system and
    DDM + DPM's paired differences, the DPM's held-out MSE / EMD and no motion / DDM from perceived input.
    A value the metric files lack is null, so the file's keys do not depend on what ran."""
    ratios = {f"{a}_over_{b}_{RATIO_KEYS[key]}": _interval(tables.our_ratio(r, key, a, b), "ratio")
              for _, key, a, b in tables.RATIOS}
    ratios["no_motion_over_ddm_perceived"] = _interval(tables.our_ratio(r, "dynamics_perceived", "no_motion",
                                                                        "ddm"), "ratio")
    plan = r.plan or {}
    variants, diffs = plan.get("table3_variants") or {}, plan.get("table3_differences") or {}
    fold = {v: {k: (variants.get(v) or {}).get(k) for k in ("success", "trials")} for v in (FOLD, *BASELINE_SYSTEMS)}
    fold.update({f"{FOLD}_minus_{v}": _interval(diffs.get(f"{FOLD}_minus_{v}"), "difference")
                 for v in BASELINE_SYSTEMS})
    dpm = ((r.perception or {}).get("methods") or {}).get("dpm") or {}
    return {"ratios": ratios, "fold": fold,
            "dpm": {k: (dpm.get(k) or {}).get("mean") for k in ("mse_mm2", "emd_mm")}}


def write_headline(reports: Path, garment: str) -> Path:
    """Write <reports>/metrics/<garment>/headline.json from that garment's metric files there."""
    out = Path(reports) / "metrics" / garment / HEADLINE
    write_json(out, headline(read_metrics(Path(reports), [garment])[garment]))
    return out


def render(results: dict) -> str:
    """The whole summary.md text; results: {garment: anything with .perception, .dynamics and .plan}
    (GarmentResults in the report stage, GarmentMetrics from read_metrics)."""
    parts = [
        "# Summary: the paper's headline claims, this run against the published values",
        "",
        "Generated from `metrics/<garment>/*.json` by the `report` stage (or `python -m "
        "uniclothdiff.report.summary FOLDER`); do not edit. The full tables, with the run's code and params "
        "hashes and data sizes: [tables.md](tables.md); how to read them: [README.md](README.md).",
        "",
        "- **MSE ratios** are a baseline's mean MSE over ours on the same held-out items: above 1 is the "
        "paper's ordering. The interval is a paired bootstrap 95% interval over the items (`paired n`).",
        "- **Fold success** is successes/trials of the fold task's system-variant trials (Wilson 95% "
        "interval); the paper's are real-robot trials. A difference is DDM + DPM's success minus the other "
        "system's, paired by trial.",
        "- **Verdict:** the paper's ordering *holds* where the interval excludes the tie (1 for a ratio, 0 for "
        "a difference), is *reversed* where it excludes the tie on the other side, and is *not resolved* "
        "otherwise.",
        "",
    ]
    for g, r in results.items():
        parts += [f"## {g}", "", tables.md_table(HEADER, ratio_rows(g, r) + fold_rows(g, r)), ""]
    if not results:
        parts += ["No garment has metrics under `metrics/`.", ""]
    return "\n".join(parts)


def write_summary(reports: Path, results: dict | None = None) -> Path:
    """Write <reports>/summary.md: from the report stage's results, or else from the metric files there. A
    folder read from disk may be a published profile's (reports/repro/), which has no README.md: its links
    then point one level up, as profile.py does for the copied tables.md."""
    reports = Path(reports)
    if results is None:
        text = tables.relink(render(read_metrics(reports)), reports)
    else:
        text = render(results)
    out = reports / SUMMARY
    write_text(out, text)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reports", help="a reports folder (reports, reports/repro): reads metrics/, writes summary.md")
    args = ap.parse_args(argv)
    if not (Path(args.reports) / "metrics").is_dir():
        print(f"error: {args.reports}/metrics: missing (not a reports folder?)", file=sys.stderr)
        return 2
    out = write_summary(Path(args.reports))
    print(f"summary: {', '.join(read_metrics(Path(args.reports)))} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
