"""Training budgets: what each model of Tables 1, 4 and 5 was given and which checkpoint validation chose.

Per model (each train stage's metrics): its parameters, optimizer steps and batch, the step whose EMA
weights validation scored best (the saved model), and its training FLOPs as torch's flop counter counts
one step (matrix products, convolutions, attention) times the steps. Wall time is no result of the inputs;
it is in timings.md.
"""
from __future__ import annotations

from ..registry import dynamics_models, perception_models
from .tables import DYNAMICS_NAMES, PERCEPTION_NAMES, md_table


def _count(x) -> str:
    """An integer count in engineering units (1.23M, 4.56 T)."""
    if x is None:
        return "n/a"
    for scale, unit in ((1e15, "P"), (1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:.3g} {unit}"
    return str(int(x))


def budget_table(results: dict) -> str:
    """One row per trained model of every garment: task, method, parameters, steps x batch, selected step,
    training FLOPs."""
    header = ["Garment", "Task", "Method", "Parameters", "Steps x batch", "Selected step", "Training FLOPs"]
    rows = []
    for g, r in results.items():
        for task, refs, names in (("perception", perception_models(g), PERCEPTION_NAMES),
                                  ("dynamics", dynamics_models(g), DYNAMICS_NAMES)):
            for role, ref in refs.items():
                m = r.training.get(ref, {})
                batch = m.get("batch_size")
                rows.append([g, task, names.get(role, role), _count(m.get("parameters")),
                             f"{m.get('steps', 'n/a')} x {batch if batch is not None else 'n/a'}",
                             str(m["selected_step"]) if m.get("selected_step") is not None else "last",
                             _count(m.get("train_flops"))])
    return md_table(header, rows)
