"""Plausibility of estimated meshes: edges against their rest lengths, self-intersections, and the perception
table's and the report's columns of them."""
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import LookupPerception, perception_observation
from uniclothdiff.evaluation.perception import perception_table
from uniclothdiff.evaluation.plausibility import (HISTOGRAM_BINS, histogram, plausibility, self_intersecting,
                                                  template_edge_ratios as edge_ratios)
from uniclothdiff.models.shape import outside_share
from uniclothdiff.evaluation.stage import _histograms_csv
from uniclothdiff.report import tables as T

# The session's square cloth (tests/conftest.py): 25 x 25 vertices on a 0.3 m grid, one diagonal per cell, so
# 25 * 24 horizontal, 24 * 25 vertical and 24 * 24 diagonal edges.
ROWS, EDGES = 25, 25 * 24 * 2 + 24 * 24
# Column 1 collapsed onto column 0 (below): the 25 edges from column 0 to 1 become 0 long; the 25 from column
# 1 to 2 become two cells long (ratio 2) and the 24 diagonals between them sqrt(5) over sqrt(2) cells (1.58),
# whichever way a cell's diagonal runs; column 1's own edges keep their length and the diagonals from column
# 0 to 1 become one cell over sqrt(2) (0.71). So 3 * 25 - 1 edges are outside [0.5, 1.25].
COLLAPSED = 3 * ROWS - 1


def _rigid(x: np.ndarray, seed: int = 0) -> np.ndarray:
    """x (V, 3) turned by a random rotation and moved."""
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return x @ (q * np.sign(np.linalg.det(q))).T + [0.2, -0.1, 0.35]


def _collapsed(template) -> np.ndarray:
    """The rest mesh with every vertex of its second column (by x) moved onto its neighbour in the first."""
    v = np.asarray(template.vertices, np.float64).copy()
    xs = np.unique(v[:, 0])
    first, second = np.flatnonzero(v[:, 0] == xs[0]), np.flatnonzero(v[:, 0] == xs[1])
    partner = {round(float(v[i, 1]), 6): i for i in first}
    for i in second:
        v[i] = v[partner[round(float(v[i, 1]), 6)]]
    return v


def _folded(template, pierce: bool) -> np.ndarray:
    """The rest mesh folded in half over the column at its middle x, the upper layer 4 mm above the lower; with
    pierce, a patch of the upper layer pushed 4 mm below the lower one (and off the grid lines, so its edges
    cross the lower layer's triangles inside)."""
    v = np.asarray(template.vertices, np.float64).copy()
    mid = np.median(np.unique(v[:, 0]))
    upper = v[:, 0] > mid
    v[upper, 0] = 2 * mid - v[upper, 0]
    v[upper, 2] = 0.004
    if pierce:
        patch = upper & (np.abs(v[:, 0] - (mid - 0.06)) < 0.02) & (np.abs(v[:, 1]) < 0.02)
        v[patch] += [0.0031, 0.0017, -0.008]
    return v


def test_the_truth_at_rest_or_rigidly_moved_is_plausible(cloth_template, tshirt_template):
    for t in (cloth_template, tshirt_template):
        meshes = np.stack([t.vertices, _rigid(t.vertices, 1), _rigid(t.vertices, 2)])
        np.testing.assert_allclose(edge_ratios(meshes, t), 1.0, rtol=1e-5)
        p = plausibility(meshes, t)
        assert p["edges_outside_pct"] == {"mean": 0.0, "ci95": 0.0, "n": 3}
        assert p["self_intersecting"]["count"] == 0 and p["self_intersecting"]["of"] == 3
        assert p["self_intersecting"]["ci95_lo_pct"] == 0.0 and 0 < p["self_intersecting"]["ci95_hi_pct"] < 100
        assert p["edge_ratio_quantiles"]["q01"] == pytest.approx(1.0, rel=1e-5)
        assert p["edge_ratio_quantiles"]["q99"] == pytest.approx(1.0, rel=1e-5)


def test_a_mesh_with_collapsed_edges_has_the_hand_counted_share_outside(cloth_template):
    t = cloth_template
    assert len(t.edges) == EDGES
    bad = _collapsed(t)
    share = outside_share(edge_ratios(bad, t))
    assert share == COLLAPSED / EDGES
    # Moved rigidly it is as implausible; the collapse stays in the plane, so nothing crosses.
    p = plausibility(np.stack([bad, _rigid(bad, 3), t.vertices]), t)
    assert p["edges_outside_pct"]["mean"] == pytest.approx(100.0 * 2 / 3 * COLLAPSED / EDGES, rel=1e-12)
    assert p["self_intersecting"]["count"] == 0
    # An item of several meshes (an episode's history) pools their edges.
    grouped = plausibility(np.stack([np.stack([bad, t.vertices]), np.stack([t.vertices, t.vertices])]), t)
    assert grouped["edges_outside_pct"]["n"] == 2
    assert grouped["edges_outside_pct"]["mean"] == pytest.approx(100.0 * (COLLAPSED / EDGES / 2) / 2, rel=1e-12)


def test_a_folded_mesh_is_flagged_only_where_one_layer_passes_through_the_other(cloth_template):
    t = cloth_template
    folded, pierced = _folded(t, pierce=False), _folded(t, pierce=True)
    assert not self_intersecting(folded[None], t)[0]  # a fold is a possible state: no edge through a triangle
    assert self_intersecting(np.stack([pierced, folded]), t).tolist() == [True, False]
    p = plausibility(np.stack([pierced, folded, t.vertices, pierced]), t)
    assert (p["self_intersecting"]["count"], p["self_intersecting"]["of"], p["self_intersecting"]["pct"]) == (2, 4, 50.0)
    lo, hi = p["self_intersecting"]["ci95_lo_pct"], p["self_intersecting"]["ci95_hi_pct"]
    assert 10 < lo < 50 < hi < 90  # the Wilson interval of 2/4
    # A history (an item of several frames) self-intersects when any of its frames does.
    assert self_intersecting(np.stack([np.stack([folded, pierced]), np.stack([folded, folded])]), t).tolist() == \
        [True, False]


def test_histograms_share_fixed_bins_and_count_every_edge(cloth_template):
    t = cloth_template
    bad = _collapsed(t)
    counts = histogram(edge_ratios(bad, t))
    assert counts.sum() == EDGES and len(counts) == len(HISTOGRAM_BINS) - 1
    assert counts[0] == ROWS  # the 0-long edges land in the lowest bin, not outside every bin
    lines = _histograms_csv({"truth": t.vertices[None], "bad": np.stack([bad, bad])}, t).splitlines()
    assert lines[0] == "ratio_lo,ratio_hi,truth,bad" and len(lines) == len(HISTOGRAM_BINS)
    cols = np.array([ln.split(",") for ln in lines[1:]], float)
    assert cols[:, 2].sum() == EDGES and cols[:, 3].sum() == 2 * EDGES
    assert cols[0, 0] == pytest.approx(0.01) and cols[-1, 1] == pytest.approx(10.0)


def test_the_perception_table_carries_plausibility_per_row_and_the_report_renders_it(cloth_template):
    t = cloth_template
    rng = np.random.default_rng(0)
    obs = [perception_observation(k, _rigid(t.vertices, k), rng) for k in range(3)]
    exact = LookupPerception({o.points.tobytes(): o.positions for o in obs})
    clumps = LookupPerception({o.points.tobytes(): _rigid(_collapsed(t), k).astype(np.float32) for k, o in enumerate(obs)})
    table = perception_table({"dpm": clumps, "template_fit": exact}, obs, emd_points=64, samples=1,
                             template=t)
    plaus = table["plausibility"]
    assert set(plaus) == {"truth", "dpm", "template_fit"}
    assert plaus["truth"]["edges_outside_pct"]["mean"] == 0.0 and plaus["template_fit"]["self_intersecting"]["count"] == 0
    assert plaus["dpm"]["edges_outside_pct"]["mean"] == pytest.approx(100.0 * COLLAPSED / EDGES, rel=1e-6)

    def numbers_only(x):  # metrics JSON: numbers, lists and dicts of them, nothing else
        return all(map(numbers_only, x.values() if isinstance(x, dict) else x)) if isinstance(x, (dict, list)) \
            else isinstance(x, (int, float)) and not isinstance(x, bool)
    assert numbers_only(plaus)
    assert "plausibility" not in perception_table({"dpm": exact}, obs, emd_points=64, samples=1)

    md = T.table1({"cloth": SimpleNamespace(perception=table)}, T.Notes())
    rows = {c[1]: c for c in ([x.strip() for x in ln.strip("|").split("|")] for ln in md.splitlines()[2:])}
    assert md.splitlines()[0].endswith("| edges outside [0.5, 1.25] of rest % | self-intersecting [95% CI] |")
    assert rows["**DPM**"][12:] == [T.ours(plaus["dpm"]["edges_outside_pct"]), "0/3 [0%, 56%]"]
    assert rows["**DPM**"][12].startswith("4.17 ± ")  # 74 of 1776 edges
    assert rows["Ground truth (reference)"][12:] == ["0.000 ± 0.000", "0/3 [0%, 56%]"]
