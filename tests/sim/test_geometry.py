"""The mesh-mesh geometry kernels against brute force: closest points."""
import numpy as np
import pytest

from uniclothdiff.sim import geometry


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


def test_pair_stencils_list_the_vertex_ids_of_vt_then_ee_pairs():
    faces = np.array([[0, 1, 2], [2, 3, 4]])
    edges = np.array([[0, 1], [1, 2], [3, 4]])
    idx, is_vt = geometry.pair_stencils(np.array([[4, 0], [0, 1]]), np.array([[0, 2]]), faces, edges)
    np.testing.assert_array_equal(idx, [[4, 0, 1, 2], [0, 2, 3, 4], [0, 1, 3, 4]])
    np.testing.assert_array_equal(is_vt, [True, True, False])


def test_accd_stops_a_vertex_before_it_passes_a_triangle_and_lets_a_distant_one_go():
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    idx = np.array([[0, 1, 2, 3], [4, 1, 2, 3]])
    x0 = np.vstack([[[0.2, 0.2, 0.1]], tri, [[0.2, 0.2, 0.5]]])
    x1 = x0.copy()
    x1[0, 2] = -0.1  # through the triangle
    x1[4, 2] = 0.3  # towards it, but closes less than (1 - separation) of its distance
    toi = geometry.accd(x0, x1, idx, np.array([True, True]), np.array([0.1, 0.1]), 100)
    assert 0.0 < toi[0] < 0.5 and toi[1] == 1.0
    z = x0[0, 2] + toi[0] * (x1[0, 2] - x0[0, 2])
    assert z >= 0.1 * x0[0, 2] - 1e-12  # at the time of impact the vertex still keeps the separation
