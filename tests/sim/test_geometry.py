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
