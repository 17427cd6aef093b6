"""Is an estimated mesh a possible state of the garment? Its edges against the template's rest lengths, and
its self-intersections by the simulator's own crossing check.

MSE, Chamfer and EMD do not see a mesh whose vertices sit near the surface in the wrong order (a clump of
a patch's vertices with gaps between patches): its edges do. A state the simulator saves stretches no edge
beyond its strain limit (simulate.max_strain, 10%); an edge below half its rest length has collapsed, one
beyond 125% is torn open, and a self-intersecting state is none the cloth can reach.

An item is one independent unit of a table's CI: a mesh (N, V, 3), such as one held-out observation's
estimate, or a group of meshes (N, ..., V, 3), such as one held-out episode's perceived history, whose
share is then taken over all its meshes' edges and which self-intersects when any of its meshes does.
"""
from __future__ import annotations

import numpy as np

from ..metrics import summary, wilson_interval
from ..models.shape import EDGE_RATIO_RANGE, edge_ratios, outside_share
from ..sim.intersection import crossings

# Fixed bin edges of the edge-ratio histograms (20 a decade from 0.01 to 10; a ratio beyond either end
# is counted in the end bin), so that every method, garment and run shares the same bins.
HISTOGRAM_BINS = np.logspace(-2.0, 1.0, 61)
QUANTILES = {"q01": 0.01, "q05": 0.05, "q25": 0.25, "q50": 0.5, "q75": 0.75, "q95": 0.95, "q99": 0.99}


def template_edge_ratios(meshes: np.ndarray, template) -> np.ndarray:
    """(..., E) length of every edge of meshes (..., V, 3) over its rest length in the template."""
    return edge_ratios(meshes, template.vertices, template.edges)


def self_intersecting(meshes: np.ndarray, template) -> np.ndarray:
    """(N,) bool: whether each item of meshes (N, ..., V, 3) has an edge through a triangle it shares no vertex
    with (an item of several meshes: in any of them)."""
    m = np.asarray(meshes)
    items = m.reshape(len(m), -1, *m.shape[-2:])
    return np.array([any(crossings(x, template.faces, template.edges) > 0 for x in item) for item in items],
                    dtype=bool)


def histogram(ratios: np.ndarray) -> np.ndarray:
    """(len(HISTOGRAM_BINS) - 1,) how many of the edge ratios (any shape) fall in each fixed bin."""
    r = np.clip(np.asarray(ratios, np.float64).ravel(), HISTOGRAM_BINS[0], HISTOGRAM_BINS[-1])
    return np.histogram(r, HISTOGRAM_BINS)[0]


def plausibility(meshes: np.ndarray, template) -> dict:
    """Plausibility of the items of meshes (N, ..., V, 3), numbers only (a DVC metric): the share of each
    item's edges outside EDGE_RATIO_RANGE, in percent (mean and Student-t 95% half-width over items); how
    many items self-intersect, in percent with the Wilson 95% interval; and the quantiles of every edge's
    ratio pooled."""
    m = np.asarray(meshes)
    ratios = template_edge_ratios(m, template).reshape(len(m), -1)  # an item's edges, over all its meshes
    crossed = self_intersecting(m, template)
    k, n = int(crossed.sum()), len(crossed)
    lo, hi = wilson_interval(k, n)
    q = np.quantile(ratios, list(QUANTILES.values()))
    return {"edge_range": list(EDGE_RATIO_RANGE), "edges_outside_pct": summary(outside_share(ratios) * 100.0),
            "self_intersecting": {"count": k, "of": n, "pct": 100.0 * k / n, "ci95_lo_pct": 100.0 * lo,
                                  "ci95_hi_pct": 100.0 * hi},
            "edge_ratio_quantiles": dict(zip(QUANTILES, map(float, q)))}
