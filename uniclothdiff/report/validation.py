"""Validation against the test, for the dynamics models: does the validation split, scored with the evaluate
stage's own protocol (each dynamics train stage's val_rollout_* metrics, kinds/perceived.rollout_validation),
order the methods as the held-out test does, from true and from perceived histories?"""
from __future__ import annotations

from ..registry import dynamics_models
from .tables import DYNAMICS_NAMES, md_table, number

HISTORIES = {"gt": ("dynamics_gt", "true"), "perceived": ("dynamics_perceived", "perceived")}


def _order(scores: dict[str, float]) -> list[str]:
    return sorted(scores, key=scores.get)


def validation_rows(r) -> tuple[list[list[str]], dict[str, bool]]:
    """One garment's rows (method, validation and test MSE from each history) and, per history kind, whether
    validation orders the methods as the test does (only kinds where every method has both figures)."""
    refs = dynamics_models(r.name)
    val = {h: {} for h in HISTORIES}
    test = {h: {} for h in HISTORIES}
    rows = []
    for role, ref in refs.items():
        m = r.training.get(ref, {})
        cells = [r.name, DYNAMICS_NAMES.get(role, role)]
        for h, (table, _) in HISTORIES.items():
            v = m.get(f"val_rollout_{h}_mse_m2")
            t = r.dynamics[table]["methods"].get(role, {}).get("mse_mm2", {}).get("mean")
            if v is not None:
                val[h][role] = v * 1e6
            if t is not None:
                test[h][role] = t
            cells += [number(v * 1e6) if v is not None else "n/a", number(t) if t is not None else "n/a"]
        rows.append(cells)
    nm = {h: r.training.get(next(iter(refs.values())), {}).get(f"val_rollout_{h}_no_motion_mse_m2") for h in HISTORIES}
    rows.append([r.name, DYNAMICS_NAMES["no_motion"]] + [
        c for h, (table, _) in HISTORIES.items()
        for c in (number(nm[h] * 1e6) if nm[h] is not None else "n/a",
                  number(r.dynamics[table]["methods"]["no_motion"]["mse_mm2"]["mean"]))])
    agree = {h: _order(val[h]) == _order(test[h]) for h in HISTORIES
             if len(val[h]) == len(refs) and len(test[h]) == len(refs)}
    return rows, agree


def validation_table(results: dict) -> str:
    """The table and a line per garment on whether validation ranks the methods as the test does."""
    header = ["Garment", "Method"] + [c for _, (_, label) in HISTORIES.items()
                                      for c in (f"validation, {label} history (mm²)", f"test, {label} history (mm²)")]
    rows, lines = [], []
    for g, r in results.items():
        got, agree = validation_rows(r)
        rows += got
        if agree:
            said = [f"{HISTORIES[h][1]} histories: validation {'orders' if ok else 'does not order'} the methods as "
                    "the test does" for h, ok in agree.items()]
            lines.append(f"{g}: " + "; ".join(said))
    text = md_table(header, rows)
    return text + ("\n\n" + ".\n".join(lines) + "." if lines else "")
