"""The mesh-mesh geometry kernels against brute force: broad phase, shared-vertex filter, closest points."""
import numpy as np
import pytest

from uniclothdiff.sim import geometry


def _boxes(rng, n, big=0):
    lo = rng.uniform(0.0, 1.0, (n, 3))
    ext = rng.uniform(0.0, 0.08, (n, 3))
    ext[:big] = rng.uniform(0.3, 0.6, (big, 3))  # a few large boxes (fast-moving parts): outside the grid
    return lo, lo + ext


def _overlap(amin, amax, bmin, bmax):
    return np.all((amin[:, None] <= bmax[None]) & (amax[:, None] >= bmin[None]), axis=2)


@pytest.mark.parametrize("same", [False, True])
def test_box_pairs_finds_exactly_the_overlapping_boxes(same):
    rng = np.random.default_rng(3)
    amin, amax = _boxes(rng, 300, big=3)
    bmin, bmax = (amin, amax) if same else _boxes(rng, 400, big=5)
    got = geometry.box_pairs(amin, amax, bmin, bmax, same)
    want = _overlap(amin, amax, bmin, bmax)
    if same:
        want = np.triu(want, 1)
    assert len(got) == want.sum() > 0
    assert set(map(tuple, got)) == set(zip(*np.nonzero(want)))


def test_unshared_pairs_drops_the_pairs_sharing_a_vertex_and_keeps_the_order():
    faces = np.array([[0, 1, 2], [2, 3, 4], [5, 6, 7]])
    vertices = np.arange(8)[:, None]
    vt = np.array([[3, 0], [0, 0], [7, 1], [2, 1], [5, 2], [1, 1]])
    np.testing.assert_array_equal(geometry.unshared_pairs(vt, vertices, faces), [[3, 0], [7, 1], [1, 1]])
    edges = np.array([[0, 1], [1, 2], [3, 4], [4, 0]])
    ee = np.array([[0, 2], [0, 1], [1, 3], [2, 3], [1, 2]])
    np.testing.assert_array_equal(geometry.unshared_pairs(ee, edges, edges), [[0, 2], [1, 3], [1, 2]])


def test_closest_points_match_a_dense_search():
    rng = np.random.default_rng(5)
    uv = np.array([(u, v) for u in np.linspace(0, 1, 201) for v in np.linspace(0, 1, 201) if u + v <= 1])
    st = np.stack(np.meshgrid(np.linspace(0, 1, 401), np.linspace(0, 1, 401)), -1).reshape(-1, 2)
    for _ in range(20):
        p, a, b, c = rng.normal(size=(4, 3))
        u, v, w = geometry.point_triangle_weights(p, a, b, c)
        assert min(u, v, w) >= 0.0 and u + v + w == pytest.approx(1.0)
        dense = a + uv[:, :1] * (b - a) + uv[:, 1:] * (c - a)
        assert np.linalg.norm(p - (u * a + v * b + w * c)) <= np.linalg.norm(dense - p, axis=1).min() + 1e-12
        p1, q1, p2, q2 = rng.normal(size=(4, 3))
        s, t = geometry.segment_segment_params(p1, q1, p2, q2)
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
        d = np.linalg.norm(p1 + s * (q1 - p1) - p2 - t * (q2 - p2))
        dense = p1 + st[:, :1] * (q1 - p1) - p2 - st[:, 1:] * (q2 - p2)
        assert d <= np.linalg.norm(dense, axis=1).min() + 1e-12
