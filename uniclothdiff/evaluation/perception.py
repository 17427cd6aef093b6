"""Perception table (the paper's Table 1): template-ordered mesh estimates from fused clouds.

Every method sees the same held-out observations. A diffusion model's row scores its first
sample, its `<name>_mean` row the mean of its samples; the samples' spread gives the uncertainty block. Real-world columns need captures (no
ground-truth mesh): they compare the estimate with the captured cloud itself. Given the template, the
plausibility block says of every row's estimates, and of the truth as a reference, how many of their edges
collapsed or tore and how many self-intersect (plausibility.py). With a projection (projection.py), each
method's first sample projected onto the simulator's strain limits is a row of its own, `<name>_projected`.
"""
from __future__ import annotations

import numpy as np
import torch

from ..metrics import chamfer_mm, emd_mm, summary
from ..models.predictors import estimates as mesh_estimates
from .plausibility import plausibility
from .scoring import paired_ratios, row, score_many, uncertainty


@torch.no_grad()
def capture_scores(estimates: np.ndarray, clouds: list[np.ndarray], emd_points: int, seed: int = 0) -> dict:
    """CD and EMD of mesh estimates against the captured (partial) clouds they came from.

    The EMD pairs equal-size random subsets of the estimate's vertices and the cloud's points.
    """
    rng = np.random.default_rng(seed)
    cd, emd = [], []
    for est, cloud in zip(estimates, clouds):
        n = min(len(est), len(cloud), emd_points)
        cd.append(chamfer_mm(est, cloud))
        emd.append(emd_mm(est[rng.choice(len(est), n, replace=False)], cloud[rng.choice(len(cloud), n, replace=False)]))
    return {"cd_mm": summary(cd), "emd_mm": summary(emd)}


def perception_table(methods: dict, observations: list, emd_points: int, samples: int, seed: int = 0,
                     captures: list | None = None, estimates: dict | None = None, reference: str | None = None,
                     template=None, project=None) -> dict:
    """Rows of every method on the held-out perception observations (plus captures if given).

    If `estimates` is a dict, it receives each method's scored estimates (N, V, 3). With a reference
    method, table["ratios"] holds every other method's MSE over its, paired per observation. With the
    template, table["plausibility"] holds plausibility.plausibility of the truth and of every row's estimates.
    With project (meshes -> meshes), every method also gets the row `<name>_projected` of its projected
    first sample (also in `estimates`).
    """
    clouds = np.stack([o.points for o in observations])
    truth = np.stack([o.positions for o in observations])
    table = {"methods": {}, "uncertainty": {}, "test_items": len(observations),
             "occlusion_counts": {k: sum(o.occlusion == k for o in observations)
                                  for k in sorted({o.occlusion for o in observations})},
             }
    real, per_item_mse = {}, {}
    if template is not None:
        table["plausibility"] = {"truth": plausibility(truth, template)}
    for name, predictor in methods.items():
        est = mesh_estimates(predictor, clouds, samples, seed)
        rows = {name: est[0]}
        if project is not None:
            rows[f"{name}_projected"] = project(est[0])
        if estimates is not None:
            estimates.update(rows)
        if est.shape[0] > 1:
            table["uncertainty"][name] = uncertainty(est, truth)
            rows[f"{name}_mean"] = est.mean(axis=0)
        for key, meshes in rows.items():
            per = score_many(meshes, truth, emd_points, seed)
            table["methods"][key] = row(per)
            per_item_mse[key] = per["mse_mm2"]
            if template is not None:
                table["plausibility"][key] = plausibility(meshes, template)
        if captures:
            cap = mesh_estimates(predictor, np.stack([c.points for c in captures]), 1, seed)[0]
            real[name] = capture_scores(cap, [c.points for c in captures], emd_points, seed)
    if reference is not None:
        table["ratios"] = paired_ratios(per_item_mse, reference, seed, "perception")
    if real:  # absent without captures (the report says "not measured"): metrics hold numbers only
        table["real_world"] = real
    return table
