"""Long-horizon dynamics tables (the paper's Tables 4 and 5 and Figure 5).

Every held-out episode is rolled out from the same start frame for the same number of actions
by every method, from either the simulator's states (ground-truth input) or the DPM's estimates
of the first frames (perceived input). Scores are per step; a table row averages the steps of
an episode, then reports the mean and 95% CI over episodes.
"""
from __future__ import annotations

import numpy as np

from ..data.cases import Case
from ..metrics import summary
from .scoring import METRICS, paired_ratios, row, score_many, uncertainty


def dynamics_table(rollouts: dict, cases: list[Case], emd_points: int, seed: int = 0, reference: str | None = None,
                   name: str = "dynamics") -> tuple[dict, dict]:
    """Rows and per-step curves of precomputed rollouts {method: (S, B, T, V, 3)} against the cases' truth.

    With a reference method, table["ratios"] holds every other method's MSE over its, paired per case
    (scoring.paired_ratios; `name` names the table's bootstrap streams).
    Returns (table, curves): curves[method][metric] = (means per step, CI half-widths per step).
    """
    truth = np.stack([c.truth for c in cases])
    table = {"methods": {}, "uncertainty": {}, "episodes": len(cases), "horizon": cases[0].horizon,
             "start_frame": cases[0].start}
    curves, per_case_mse = {}, {}
    for method, pred in with_sample_means(rollouts).items():
        per = score_many(pred[0], truth, emd_points, seed)  # (B, T) per metric
        table["methods"][method] = {**row({m: per[m].mean(axis=1) for m in METRICS}),
                                    "final_step_mse_mm2": summary(per["mse_mm2"][:, -1])}
        per_case_mse[method] = per["mse_mm2"].mean(axis=1)
        curves[method] = {m: [summary(per[m][:, t]) for t in range(per[m].shape[1])] for m in METRICS}
        if pred.shape[0] > 1:
            table["uncertainty"][method] = uncertainty(pred, truth)
    if reference is not None:
        table["ratios"] = paired_ratios(per_case_mse, reference, seed, name)
    return table, curves


def with_sample_means(predictions: dict) -> dict:
    """The predictions, and for each method with several samples (S, ...) its first sample (the
    method's row) followed by `<method>_mean`, the mean of its samples, as a method of its own."""
    out = {}
    for name, pred in predictions.items():
        out[name] = pred
        if pred.shape[0] > 1:
            out[f"{name}_mean"] = pred.mean(axis=0, keepdims=True)
    return out

