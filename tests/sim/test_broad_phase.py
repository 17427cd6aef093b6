"""The broad phase against brute force: overlapping boxes, the shared-vertex filter."""
import numpy as np
import pytest

from uniclothdiff.sim import broad_phase



def _boxes(rng, n, big=0):
    lo = rng.uniform(0.0, 1.0, (n, 3))
    ext = rng.uniform(0.0, 0.08, (n, 3))
    ext[:big] = rng.uniform(0.3, 0.6, (big, 3))  # a few large boxes (fast-moving parts): outside the grid
    return lo, lo + ext


def _overlap(amin, amax, bmin, bmax):
    return np.all((amin[:, None] <= bmax[None]) & (amax[:, None] >= bmin[None]), axis=2)


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("same", [False, True])
def test_box_pairs_finds_exactly_the_overlapping_boxes(same, sparse):
    rng = np.random.default_rng(3)
    amin, amax = _boxes(rng, 300, big=3)
    bmin, bmax = (amin, amax) if same else _boxes(rng, 400, big=5)
    if sparse:  # one box far away: too many grid cells for a start table, the cells are binary searched
        bmin[-1], bmax[-1] = bmin[-1] + 40.0, bmax[-1] + 40.0
    got = broad_phase.box_pairs(amin, amax, bmin, bmax, same)
    want = _overlap(amin, amax, bmin, bmax)
    if same:
        want = np.triu(want, 1)
    assert len(got) == want.sum() > 0
    assert set(map(tuple, got)) == set(zip(*np.nonzero(want)))
    assert (np.diff(got[:, 0]) >= 0).all()  # grouped by the A box


def test_unshared_pairs_drops_the_pairs_sharing_a_vertex_and_keeps_the_order():
    faces = np.array([[0, 1, 2], [2, 3, 4], [5, 6, 7]])
    vertices = np.arange(8)[:, None]
    vt = np.array([[3, 0], [0, 0], [7, 1], [2, 1], [5, 2], [1, 1]])
    np.testing.assert_array_equal(broad_phase.unshared_pairs(vt, vertices, faces), [[3, 0], [7, 1], [1, 1]])
    edges = np.array([[0, 1], [1, 2], [3, 4], [4, 0]])
    ee = np.array([[0, 2], [0, 1], [1, 3], [2, 3], [1, 2]])
    np.testing.assert_array_equal(broad_phase.unshared_pairs(ee, edges, edges), [[0, 2], [1, 3], [1, 2]])
