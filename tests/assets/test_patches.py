"""Geodesic farthest-point patch partition."""
import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from uniclothdiff.assets.garments import square_cloth, tshirt
from uniclothdiff.assets.patches import edge_graph, patch_partition
from uniclothdiff.assets.template import mesh_edges


def _square(n=15):
    v, f = square_cloth(n, 1.0)
    return v, mesh_edges(f)[0]


@pytest.mark.parametrize("p", [1, 7, 32])
def test_every_vertex_assigned_and_cells_nonempty(p):
    v, e = _square()
    centres, assign = patch_partition(v, e, p, seed=0)
    assert centres.shape == (p,) and len(np.unique(centres)) == p
    assert assign.shape == (len(v),) and assign.dtype == np.int64
    assert assign.min() >= 0 and assign.max() < p
    assert (np.bincount(assign, minlength=p) > 0).all()
    assert (assign[centres] == np.arange(p)).all()


def test_deterministic_for_seed():
    v, e = _square()
    a = patch_partition(v, e, 9, seed=4)
    b = patch_partition(v, e, 9, seed=4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    c = patch_partition(v, e, 9, seed=5)
    assert not np.array_equal(a[0], c[0])


def test_cells_are_geodesic_voronoi_and_centres_farthest():
    # On a shirt the panels are 1 cm apart in space but far apart over the surface.
    v, f, _ = tshirt(13, 0.5, 0.7, 0.2, 0.18, 0.18, 0.01)
    e = mesh_edges(f)[0]
    centres, assign = patch_partition(v, e, 6, seed=2)
    d = dijkstra(edge_graph(v, e), directed=False, indices=centres)
    assert np.allclose(d[assign, np.arange(len(v))], d.min(axis=0))
    for k in range(1, 6):
        assert np.isclose(d[:k].min(axis=0)[centres[k]], d[:k].min(axis=0).max())


def test_too_many_patches_and_disconnected():
    v, e = _square(4)
    with pytest.raises(ValueError, match="exceeds"):
        patch_partition(v, e, 17, seed=0)
    # Two separate squares: each component must get a centre.
    v2 = np.concatenate([v, v + [5.0, 0.0, 0.0]])
    e2 = np.concatenate([e, e + len(v)])
    centres, assign = patch_partition(v2, e2, 2, seed=0)
    assert {int(c) // len(v) for c in centres} == {0, 1}
    assert (assign[: len(v)] == assign[0]).all() and (assign[len(v):] == assign[-1]).all()
    centres, assign = patch_partition(np.concatenate([v2, v2 + [0, 9.0, 0]]),
                                      np.concatenate([e2, e2 + len(v2)]), 3, seed=1)
    assert (np.bincount(assign, minlength=3) > 0).all()
