"""Is an estimated mesh a possible state of the garment? Its edges against the template's rest lengths, and
its self-intersections by the simulator's own crossing check.

MSE, Chamfer and EMD do not see a mesh whose vertices sit near the surface in the wrong order (a clump of
a patch's vertices with gaps between patches): its edges do. A state the simulator saves keeps every edge
within its strain limit (10%); an edge below half its rest length has collapsed, one beyond 125% is torn
open, and a self-intersecting state is none the cloth can reach.
"""
from __future__ import annotations

import numpy as np

from ..metrics import summary, wilson_interval
from ..models.shape import EDGE_RATIO_RANGE, edge_ratios, outside_share

def template_edge_ratios(meshes: np.ndarray, template) -> np.ndarray:
    """(..., E) length of every edge of meshes (..., V, 3) over its rest length in the template."""
    return edge_ratios(meshes, template.vertices, template.edges)


def self_intersecting(meshes: np.ndarray, template) -> np.ndarray:
    """(N,) bool: whether each mesh (N, V, 3) has an edge through a triangle it shares no vertex with."""
    from ..sim.intersection import crossings

    return np.array([crossings(m, template.faces, template.edges) > 0 for m in np.asarray(meshes)], dtype=bool)


def plausibility(meshes: np.ndarray, template) -> dict:
    """Per-mesh plausibility of meshes (N, V, 3): the share of edges outside EDGE_RATIO_RANGE (mean and 95%
    CI over the meshes) and the share of self-intersecting meshes (with its Wilson 95% interval), plus the
    edges' ratios pooled, as quantiles (for the report's distribution figure)."""
    ratios = template_edge_ratios(meshes, template)
    crossed = self_intersecting(meshes, template)
    lo, hi = wilson_interval(int(crossed.sum()), len(crossed))
    q = np.quantile(ratios, [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99])
    return {"edges_outside": summary(outside_share(ratios) * 100.0), "edge_range": list(EDGE_RATIO_RANGE),
            "self_intersecting": {"count": int(crossed.sum()), "of": len(crossed),
                                  "percent": float(crossed.mean() * 100.0), "ci95": [lo * 100.0, hi * 100.0]},
            "edge_ratio_quantiles": dict(zip(("q01", "q05", "q25", "q50", "q75", "q95", "q99"), map(float, q)))}
