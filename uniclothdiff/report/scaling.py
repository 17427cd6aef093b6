"""The data-scaling study: held-out MSE against training-set size, from `dvc exp show --json`.

Each experiment of the study (`scripts/scaling`: one `scale-<share>` per share) reruns the study's trainings
and evaluate on a fraction of the training data (`train_subset`; the held-out sets do not change). This
module reads the named experiments and their baseline commit (fraction 1) from the JSON that `dvc exp show
--json` prints, refusing if any of them is missing or failed, and writes `reports/scaling.md` and
`reports/figures/scaling.png`: per garment, the dynamics models (from ground-truth input) against
training transitions and the perception models against training observations, each point the held-out
mean with its 95% CI, and a power law MSE = a n^b fitted per method by least squares in log-log. Where
two methods' fits cross, the table says at which training size (an extrapolation beyond the measured
sizes is marked as one).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.npz import write_text
from .tables import md_table, number

# (family, metrics file, methods, training metrics file that counts the data, its count key, axis label)
FAMILIES = (
    ("dynamics", "dynamics_gt", ("ddm", "transformer", "gnn"), "train_ddm-{g}-diffusion", "train_transitions",
     "training transitions"),
    ("perception", "perception", ("dpm", "transformer", "template_fit"), "train_dpm-{g}-diffusion", "train_items",
     "training observations"),
)
LABELS = {"ddm": "DDM", "dpm": "DPM", "transformer": "Transformer", "gnn": "GNN", "template_fit": "Template fit"}


@dataclass(frozen=True)
class Point:
    experiment: str
    subset: float
    size: int  # training transitions or observations
    mean: float  # held-out MSE, mm^2
    ci95: float | None


def _baseline(exp_show: list, baseline: str) -> dict:
    """The entry of the baseline commit in `dvc exp show --json` output: its sha, a prefix of it, or the name
    DVC shows for it (a branch or tag). Exactly one entry must match, so that no other commit's experiments
    are read."""
    found = [e for e in exp_show if baseline and e.get("rev") != "workspace"
             and (str(e.get("rev", "")).startswith(baseline) or e.get("name") == baseline)]
    if len(found) != 1:
        where = "is not a revision of" if not found else f"matches {len(found)} revisions of"
        raise ValueError(f"--baseline {baseline} {where} the dvc exp show output "
                         f"(run dvc exp show --json --rev {baseline})")
    if not found[0].get("data") or found[0].get("error"):
        raise ValueError(f"--baseline {baseline}: dvc exp show has no results for it{_error(found[0])}")
    return found[0]


def _error(state: dict) -> str:
    """What `dvc exp show` says went wrong with a revision, as " (type: message)"; "" where it says nothing."""
    err = state.get("error") or {}
    return f" ({err.get('type') or 'error'}: {' '.join(str(err.get('msg')).split())})" if err else ""


def _runs(entry: dict) -> dict[str, list[tuple[str | None, dict]]]:
    """{experiment name: [(executor state, ExpState), ...]} of the experiments derived from a baseline entry;
    the state is None for a finished experiment outside DVC's queue."""
    out: dict = {}
    for rng in entry.get("experiments") or []:
        head = (rng.get("revs") or [{}])[0]  # the experiment's last commit
        name = rng.get("name") or head.get("name")
        if name:
            out.setdefault(name, []).append(((rng.get("executor") or {}).get("state"), head))
    return out


def _outcome(runs: list[tuple[str | None, dict]]) -> tuple[dict | None, str]:
    """An experiment's one finished result (data, "") or (None, why not): missing, still queued or running,
    failed (DVC's error), or finished more than once under this baseline."""
    done = [s for state, s in runs if state in (None, "success") and s.get("data") and not s.get("error")]
    if len(done) == 1:
        return {**done[0]["data"], "rev": done[0].get("rev")}, ""
    if done:
        return None, f"finished {len(done)} times"
    if not runs:
        return None, "missing"
    state, s = runs[0]
    return None, state if state in ("queued", "running") else f"failed{_error(s)}"


def select(exp_show: list, baseline: str, names: list[str]) -> list[tuple[str, dict]]:
    """(name, data) of the baseline commit (fraction 1; named by its short sha) and of each named experiment
    derived from it, in that order, from `dvc exp show --json` output (DVC 3).

    Read by name, not by training size: another experiment on the same commit is never picked up. Refuses
    in one line naming every expected experiment that is missing, unfinished or failed."""
    entry = _baseline(exp_show, baseline)
    runs = _runs(entry)
    out, bad = [(entry.get("name") or entry["rev"][:7], {**entry["data"], "rev": entry.get("rev")})], []
    for name in names:
        data, why = _outcome(runs.get(name, []))
        if data is None:
            bad.append(f"{name} {why}")
        else:
            out.append((name, data))
    if bad:
        raise ValueError(f"--experiment: under baseline {entry['rev'][:7]} in dvc exp show: {'; '.join(bad)} "
                         "(rerun bash scripts/scaling)")
    return out


def _file(data: dict, kind: str, path: str) -> dict | None:
    """The parsed content of one params or metrics file of an experiment (None if absent or failed)."""
    return ((data.get(kind) or {}).get(path) or {}).get("data")


def _detail(data: dict, path: str) -> dict | None:
    """A metric file of an experiment: from `dvc exp show` where it lists it, else from the experiment's
    commit. The study's DVC metrics are the headline files only; the train and evaluate stages' detail files
    are git-tracked outputs, committed with every experiment. A commit that lacks the file is an error naming
    both, never a silently missing point."""
    shown = _file(data, "metrics", path)
    if shown is not None or not data.get("rev"):
        return shown
    import subprocess

    done = subprocess.run(["git", "show", f"{data['rev']}:{path}"], capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"experiment commit {data['rev'][:7]} has no {path} (did its evaluate and train stages run?)")
    return json.loads(done.stdout)


def collect(experiments: list[tuple[str, dict]], garments: list[str]) -> dict:
    """{garment: {family: {method: [Point, ...] sorted by size}}} from the (name, data) of the experiments
    (select) that have them.

    Experiments with the same training size (e.g. the baseline commit and an experiment at subset 1)
    are kept once, the first in the list's order."""
    out: dict = {g: {f[0]: {m: [] for m in f[2]} for f in FAMILIES} for g in garments}
    seen: set = set()
    for name, data in experiments:
        params = _file(data, "params", "params.yaml") or {}
        subset = float(params.get("train_subset", 1.0))
        for g in garments:
            for family, table, methods, train_file, count_key, _ in FAMILIES:
                counts = _detail(data, f"reports/metrics/{train_file.format(g=g)}.json") or {}
                metrics = _detail(data, f"reports/metrics/{g}/{table}.json") or {}
                size = counts.get(count_key)
                if not size or (g, family, size) in seen:
                    continue
                seen.add((g, family, size))
                for m in methods:
                    s = (metrics.get("methods") or {}).get(m, {}).get("mse_mm2")
                    if s and s.get("mean"):
                        out[g][family][m].append(Point(name, subset, int(size), float(s["mean"]), s.get("ci95")))
    for g in out:
        for family in out[g]:
            for m in out[g][family]:
                out[g][family][m].sort(key=lambda p: p.size)
    return out


def power_law(points: list[Point]) -> dict | None:
    """Least-squares fit of log MSE = log a + b log n: {"a", "b", "b_se", "sizes"}; None under 2 sizes."""
    if len({p.size for p in points}) < 2:
        return None
    x = np.log([p.size for p in points])
    y = np.log([p.mean for p in points])
    design = np.stack([np.ones_like(x), x], axis=1)
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    resid = y - design @ coef
    dof = len(x) - 2
    b_se = None
    if dof > 0:
        cov = (resid @ resid / dof) * np.linalg.inv(design.T @ design)
        b_se = float(math.sqrt(cov[1, 1]))
    return {"a": float(math.exp(coef[0])), "b": float(coef[1]), "b_se": b_se,
            "sizes": (min(p.size for p in points), max(p.size for p in points))}


def crossing(f: dict, g: dict) -> float | None:
    """The training size where two power laws meet (None if they are parallel)."""
    if f is None or g is None or math.isclose(f["b"], g["b"]):
        return None
    return math.exp(math.log(g["a"] / f["a"]) / (f["b"] - g["b"]))


def _fit_cell(fit: dict | None) -> str:
    if fit is None:
        return "n/a (one size)"
    se = f" ± {fit['b_se']:.2f}" if fit["b_se"] is not None else ""
    return f"{number(fit['a'])} n^({fit['b']:.2f}{se})"


def _crossing_cell(f: dict | None, g: dict | None) -> str:
    n = crossing(f, g)
    if n is None:
        return "none (parallel or unfitted)"
    lo, hi = min(f["sizes"][0], g["sizes"][0]), max(f["sizes"][1], g["sizes"][1])
    where = "within the measured sizes" if lo <= n <= hi else "extrapolated"
    return f"{n:,.0f} ({where})" if n < 1e12 else "beyond 10^12 (extrapolated)"


def render(collected: dict, command: str) -> str:
    """reports/scaling.md."""
    lines = ["# Data scaling", "",
             "Held-out MSE (mm², mean ± Student-t 95% CI over held-out items) against training-set size; each "
             "size is one DVC experiment (`train_subset`), the held-out sets are the default study's. Fits: "
             "least squares in log-log, the exponent ± its standard error. Only the data changes: every size "
             "trains for the params' own steps and batch (the same compute), so a flat curve says the model "
             "is limited by its training budget or its size at this scale, not by its data.", "",
             f"Regenerate: `{command}`", ""]
    for g, families in collected.items():
        for family, _, methods, _, _, axis in FAMILIES:
            series = families[family]
            sizes = sorted({p.size for m in methods for p in series[m]})
            lines += [f"## {g}: {family} ({axis})", ""]
            if not sizes:
                lines += ["no experiment has these metrics", ""]
                continue
            rows = []
            for n in sizes:
                row = [f"{n:,}"]
                for m in methods:
                    p = next((p for p in series[m] if p.size == n), None)
                    row.append("—" if p is None else
                               f"{number(p.mean)} ± {number(p.ci95)}" if p.ci95 is not None else number(p.mean))
                rows.append(row)
            fits = {m: power_law(series[m]) for m in methods}
            rows.append(["fit"] + [_fit_cell(fits[m]) for m in methods])
            lines += [md_table([axis] + [LABELS[m] for m in methods], rows), ""]
            first = methods[0]
            lines += [f"- {LABELS[m]} and {LABELS[first]} fits cross at: {_crossing_cell(fits[m], fits[first])}"
                      for m in methods[1:]]
            lines.append("")
    return "\n".join(lines)


def figure(collected: dict, path: Path) -> Path:
    """reports/figures/scaling.png: a log-log panel per garment and family, CIs as error bars, fits as lines."""
    from .figures import COLORS, figure as styled

    garments = list(collected)
    with styled(path, figsize=(4.8 * len(FAMILIES), 3.6 * len(garments)), layout="constrained") as fig:
        axes = fig.subplots(len(garments), len(FAMILIES), squeeze=False)
        for i, g in enumerate(garments):
            for j, (family, _, methods, _, _, axis) in enumerate(FAMILIES):
                ax = axes[i][j]
                for m in methods:
                    pts = collected[g][family][m]
                    if not pts:
                        continue
                    n = np.array([p.size for p in pts], float)
                    y = np.array([p.mean for p in pts])
                    ci = np.array([p.ci95 or 0.0 for p in pts])
                    ax.errorbar(n, y, yerr=np.minimum(ci, 0.95 * y), fmt="o", color=COLORS[m], capsize=3,
                                label=LABELS[m])
                    fit = power_law(pts)
                    if fit:
                        grid = np.geomspace(n.min(), n.max(), 50)
                        ax.plot(grid, fit["a"] * grid ** fit["b"], color=COLORS[m], lw=1,
                                label=f"{LABELS[m]} ~ n^{fit['b']:.2f}")
                ax.set_xscale("log")
                ax.set_yscale("log")
                ax.set_xlabel(axis)
                ax.set_ylabel("held-out MSE (mm²)")
                ax.set_title(f"{g}: {family}")
                ax.legend(fontsize=7, ncols=2)
    return path


def write_scaling(exp_show: list, garments: list[str], reports: Path, command: str, baseline: str,
                  names: list[str]) -> dict:
    """Write reports/scaling.md and reports/figures/scaling.png from the baseline commit and the named
    experiments; returns what was collected. Writes nothing if any of them is missing or failed."""
    collected = collect(select(exp_show, baseline, names), garments)
    if not any(pts for fam in collected.values() for series in fam.values() for pts in series.values()):
        raise ValueError("dvc exp show output has no experiment with training counts and evaluate metrics "
                         "(run the scaling study first: scripts/scaling)")
    table = render(collected, command)  # before any write: a failure here leaves both outputs as they were
    figure(collected, Path(reports) / "figures" / "scaling.png")
    write_text(Path(reports) / "scaling.md", table)
    return collected


def exp_show_json(path: str | None, baseline: str) -> list:
    """The revisions of `dvc exp show --json`: read from a saved file, or from running it here on the
    baseline commit (`--rev`), whose experiments are the study's."""
    import subprocess

    if path:
        text = Path(path).read_text()
    else:
        done = subprocess.run(["dvc", "exp", "show", "--json", "--rev", baseline], capture_output=True, text=True)
        if done.returncode != 0:
            raise ValueError(f"dvc exp show --json failed: {done.stderr.strip().splitlines()[-1:]}")
        text = done.stdout
    try:
        exp_show = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"--exp-show: not the JSON of `dvc exp show --json` ({err.msg}, line {err.lineno})") from None
    if not isinstance(exp_show, list):
        raise ValueError("--exp-show: not the JSON of `dvc exp show --json` (expected a list of revisions)")
    return exp_show


def spans(collected: dict) -> list[str]:
    """The training sizes the study spans per model family, for the verb's summary."""
    out = []
    for family in ("dynamics", "perception"):
        sizes = sorted({p.size for fam in collected.values() for pts in fam[family].values() for p in pts})
        if sizes:
            out.append(f"{family} {len(sizes)} training sizes ({sizes[0]:,} to {sizes[-1]:,})")
    return out
