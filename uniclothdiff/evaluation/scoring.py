"""Per-item scores of predicted meshes against ground truth, and table rows with 95% CIs."""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .. import seeds
from ..metrics import chamfer_mm, emd_mm, paired_ratio, per_vertex_spread_mm, spearman, summary, vertex_mse_mm2

METRICS = ("mse_mm2", "cd_mm", "emd_mm")


def score(pred: np.ndarray, truth: np.ndarray, emd_points: int, seed: int = 0) -> dict[str, float]:
    """MSE, Chamfer and EMD of one predicted mesh (V, 3) against the true one (metres in)."""
    return {"mse_mm2": vertex_mse_mm2(pred, truth), "cd_mm": chamfer_mm(pred, truth),
            "emd_mm": emd_mm(pred, truth, max_points=emd_points, seed=seed)}


def score_many(pred: np.ndarray, truth: np.ndarray, emd_points: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Scores of (..., V, 3) predictions, one per leading index: arrays of shape pred.shape[:-2]."""
    lead = pred.shape[:-2]
    flat_p, flat_t = pred.reshape(-1, *pred.shape[-2:]), truth.reshape(-1, *truth.shape[-2:])
    # The exact EMD (a 512 x 512 assignment, ~50 ms) is most of an evaluate stage's time; scipy's solver
    # releases the GIL, so the items are scored on every core (the same numbers as one by one).
    with ThreadPoolExecutor(max(1, min(len(flat_p), os.cpu_count() or 1))) as pool:
        rows = list(pool.map(lambda pt: score(pt[0], pt[1], emd_points, seed), zip(flat_p, flat_t)))
    return {m: np.array([r[m] for r in rows]).reshape(lead) for m in METRICS}


def row(per_item: dict[str, np.ndarray]) -> dict:
    """A table row: each metric's mean and 95% CI half-width over items."""
    return {m: summary(np.asarray(per_item[m]).ravel()) for m in METRICS}


def paired_ratios(per_item_mse: dict[str, np.ndarray], reference: str, seed: int, table: str) -> dict:
    """Every method's mean MSE over the reference method's (e.g. `gnn_over_ddm`), paired per held-out item,
    with its bootstrap 95% interval (metrics.paired_ratio; each ratio its own seeds.bootstrap stream)."""
    if reference not in per_item_mse:
        return {}
    ref = per_item_mse[reference]
    return {f"{m}_over_{reference}": paired_ratio(v, ref, seeds.bootstrap(seed, f"{table}/{m}_over_{reference}"))
            for m, v in per_item_mse.items() if m != reference}


def finite_or_none(x: float) -> float | None:
    """JSON has no NaN: an undefined number is written as null."""
    return float(x) if np.isfinite(x) else None


def uncertainty(samples: np.ndarray, truth: np.ndarray) -> dict:
    """How well the spread of S samples (S, N, ..., V, 3) flags the error of their mean (N, ..., V, 3).

    Per vertex: spread = sqrt of the summed per-axis variance over samples, error = distance of
    the sample mean to the truth (both mm). Reports their Spearman rank correlation pooled over
    every vertex of every item, its mean over items, and the MSE of the sample mean.
    """
    spread = per_vertex_spread_mm(samples)
    mean = samples.mean(axis=0)
    err = np.linalg.norm(mean - truth, axis=-1) * 1e3
    per_item = [spearman(s.ravel(), e.ravel()) for s, e in zip(spread, err)]
    return {"samples": int(samples.shape[0]), "mean_spread_mm": float(spread.mean()),
            "spearman_pooled": finite_or_none(spearman(spread.ravel(), err.ravel())),
            "spearman_per_item": summary([r for r in per_item if np.isfinite(r)] or [np.nan]),
            "sample_mean_mse_mm2": vertex_mse_mm2(mean, truth)}
