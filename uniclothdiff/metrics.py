"""Evaluation metrics for predicted cloth states (numpy + scipy only).

All point inputs are in metres (float32 or float64, computed in float64); distances come out in
millimetres (mm) and squared distances in mm^2.

Conventions:
  * ``vertex_mse_mm2``: mean over vertices (and leading axes) of the squared per-vertex L2 error.
  * ``chamfer_mm``: symmetric Chamfer distance with Euclidean (NOT squared) nearest-neighbour
    distances, ``0.5 * (mean_a min_b |a-b| + mean_b min_a |b-a|)``.
  * ``emd_mm``: exact Earth Mover's distance between equal-size sets, the mean Euclidean distance
    of the optimal one-to-one assignment.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

_MM = 1e3


def _points(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"expected a point set of shape (N, 3), got {x.shape}")
    return x


def vertex_mse_mm2(pred, truth) -> float:
    """Mean squared per-vertex L2 error in mm^2; ``pred``/``truth`` (..., V, 3), same order."""
    pred, truth = np.asarray(pred, np.float64), np.asarray(truth, np.float64)
    if pred.shape != truth.shape:
        raise ValueError(f"shape mismatch: pred {pred.shape} vs truth {truth.shape}")
    return float(np.mean(np.sum((pred - truth) ** 2, axis=-1)) * _MM**2)


def chamfer_mm(a, b) -> float:
    """Symmetric Euclidean Chamfer distance (see module docstring) of (N,3) and (M,3), in mm."""
    return float(chamfer_many_m(_points(a)[None], b)[0] * _MM)


def chamfer_many_m(sets, target) -> np.ndarray:
    """Symmetric Euclidean Chamfer distance (m) of each of N point sets (N, V, 3) to one target (M, 3):
    (N,). One KD-tree of the target answers every set's queries; each set's own tree answers the
    target's. Exact nearest-neighbour distances, at a fraction of a dense (N, V, M) distance matrix's cost."""
    sets, target = np.asarray(sets, dtype=np.float64), _points(target)
    if sets.ndim != 3 or sets.shape[-1] != 3:
        raise ValueError(f"expected point sets of shape (N, V, 3), got {sets.shape}")
    to_target = cKDTree(target).query(sets.reshape(-1, 3))[0].reshape(sets.shape[:2]).mean(axis=1)
    from_target = np.array([cKDTree(s).query(target)[0].mean() for s in sets])
    return 0.5 * (to_target + from_target)


def emd_mm(a, b, max_points: int | None = None, seed: int = 0) -> float:
    """Exact EMD (mean Euclidean distance of the optimal 1-1 assignment) of equal-size sets, in mm.

    If ``max_points`` is given and N > max_points, the SAME ``max_points`` indices (drawn without
    replacement by ``np.random.default_rng(seed)``) are taken from both sets: the sets are
    template-ordered meshes, so equal indices are corresponding vertices.
    """
    a, b = _points(a), _points(b)
    if len(a) != len(b):
        raise ValueError(f"emd_mm needs equal-size sets, got {len(a)} and {len(b)} points")
    if max_points is not None and len(a) > max_points:
        idx = np.random.default_rng(seed).choice(len(a), size=max_points, replace=False)
        a, b = a[idx], b[idx]
    cost = cdist(a, b)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean() * _MM)


def mean_ci95(values) -> tuple[float, float]:
    """Mean and Student-t 95% CI half-width of the mean (half-width nan for n < 2)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        raise ValueError("mean_ci95 needs at least one value")
    n = v.size
    if n < 2:
        return float(v.mean()), float("nan")
    half = stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / np.sqrt(n)
    return float(v.mean()), float(half)


def summary(values) -> dict:
    """JSON-friendly ``{"mean", "ci95", "n"}``; nan becomes None."""
    m, h = mean_ci95(values)
    clean = lambda x: None if np.isnan(x) else float(x)  # noqa: E731
    return {"mean": clean(m), "ci95": clean(h), "n": int(np.asarray(values).size)}


BOOTSTRAP_RESAMPLES = 10_000


def _resample_means(values: np.ndarray, rng: np.random.Generator, resamples: int) -> np.ndarray:
    """(k, n) per-item values -> (k, resamples) means over items resampled with replacement, the SAME
    items for all k rows (a paired bootstrap: every resample keeps each item's values together)."""
    n = values.shape[1]
    idx = rng.integers(0, n, size=(resamples, n))
    return values[:, idx].mean(axis=2)


def _paired(a, b) -> np.ndarray:
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape or a.size == 0:
        raise ValueError(f"a paired statistic needs two equal, non-empty sets of per-item values, got {a.size} "
                         f"and {b.size}")
    return np.stack([a, b])


def paired_ratio(numerator, denominator, seed: np.random.SeedSequence | int = 0,
                 resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """Ratio of the means of two methods' per-item scores on the same items, with its paired bootstrap
    95% percentile interval: {"ratio", "ci95_lo", "ci95_hi", "n"} (None where undefined)."""
    v = _paired(numerator, denominator)
    ratio = v[0].mean() / v[1].mean() if v[1].mean() > 0 else float("nan")
    lo = hi = float("nan")
    if v.shape[1] > 1 and np.isfinite(ratio):
        m = _resample_means(v, np.random.default_rng(seed), resamples)
        with np.errstate(divide="ignore", invalid="ignore"):
            lo, hi = np.percentile(m[0] / m[1], [2.5, 97.5])
    clean = lambda x: float(x) if np.isfinite(x) else None  # noqa: E731
    return {"ratio": clean(ratio), "ci95_lo": clean(lo), "ci95_hi": clean(hi), "n": int(v.shape[1])}


def paired_difference(a, b, seed: np.random.SeedSequence | int = 0, resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """Difference of the means of paired per-item values (a - b, e.g. two systems' successes on the same
    trials), with its paired bootstrap 95% percentile interval: {"difference", "ci95_lo", "ci95_hi", "n"}."""
    v = _paired(a, b)
    diff = float(v[0].mean() - v[1].mean())
    lo = hi = None
    if v.shape[1] > 1:
        m = _resample_means(v, np.random.default_rng(seed), resamples)
        lo, hi = (float(x) for x in np.percentile(m[0] - m[1], [2.5, 97.5]))
    return {"difference": diff, "ci95_lo": lo, "ci95_hi": hi, "n": int(v.shape[1])}


def per_vertex_spread_mm(samples) -> np.ndarray:
    """(S, ..., V, 3) -> (..., V): sqrt of summed per-axis variance over samples (ddof=0), mm."""
    s = np.asarray(samples, dtype=np.float64)
    return np.sqrt(np.var(s, axis=0).sum(axis=-1)) * _MM


def spearman(x, y) -> float:
    """Spearman rank correlation of two flat arrays; nan if either is constant."""
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise ValueError(f"spearman needs equal lengths, got {x.size} and {y.size}")
    if x.size < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(stats.spearmanr(x, y)[0])


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95% interval of a success rate k / n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, mid - half), min(1.0, mid + half))
