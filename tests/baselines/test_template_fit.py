"""Template-fit perception baseline: mesh-graph averaging, output frame and a training signal."""
import numpy as np
import pytest
import torch
from helpers import overfit_losses

from uniclothdiff.assets import build_template
from uniclothdiff.baselines.template_fit import TemplateFitNet, TemplateFitPredictor, mean_adjacency
from uniclothdiff.config import SquareSpec
from uniclothdiff.data.datasets import PerceptionStats


@pytest.fixture(scope="module")
def template():
    return build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)


def _net(template, seed=0):
    torch.manual_seed(seed)
    return TemplateFitNet(template.vertices, template.edges, hidden=36, layers=2, groups=16, group_size=8)


def _clouds(b=2, n=128, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, n, 3, generator=g) * torch.tensor([0.1, 0.1, 0.01])


def test_mean_adjacency_averages_over_mesh_neighbours(template):
    v = template.n_vertices
    index, value = mean_adjacency(v, template.edges)
    a = torch.sparse_coo_tensor(index, value, (v, v), check_invariants=True).coalesce().to_dense()
    torch.testing.assert_close(a.sum(dim=1), torch.ones(v))  # every template vertex has a neighbour
    mesh = torch.zeros(v, v, dtype=torch.bool)
    e = torch.tensor(np.asarray(template.edges))
    mesh[e[:, 0], e[:, 1]] = True
    mesh[e[:, 1], e[:, 0]] = True
    assert torch.equal(a > 0, mesh)  # nonzero exactly on (both directions of) the mesh edges
    # Each row's weights are equal: a plain mean over the neighbours.
    deg = mesh.sum(dim=1).float()
    torch.testing.assert_close(a[mesh], (1.0 / deg)[:, None].expand(v, v)[mesh])


def test_mean_adjacency_of_an_isolated_vertex_is_an_empty_row():
    index, value = mean_adjacency(4, [[0, 1], [1, 2]])
    a = torch.sparse_coo_tensor(index, value, (4, 4), check_invariants=True).to_dense()
    torch.testing.assert_close(a, torch.tensor([[0, 1, 0, 0], [0.5, 0, 0.5, 0], [0, 1, 0, 0], [0, 0, 0, 0.0]]))


def test_template_fit_net_output_shape(template):
    out = _net(template)(_clouds(3))
    assert out.shape == (3, template.n_vertices, 3) and torch.isfinite(out).all()


def test_a_prediction_is_in_metres_and_undoes_the_centring(template):
    pred = TemplateFitPredictor(_net(template), PerceptionStats(0.05))
    cloud = _clouds(2)
    out = pred.predict(cloud)
    assert out.shape == (1, 2, template.n_vertices, 3)
    # The same normalisation by hand: centred, scaled in, scaled out, re-centred.
    centre = cloud.mean(dim=1, keepdim=True)
    with torch.no_grad():
        by_hand = pred.net((cloud - centre) / 0.05) * 0.05 + centre
    torch.testing.assert_close(out[0], by_hand, atol=1e-6, rtol=0)
    # The network only sees centred clouds, so a shifted cloud gives the shifted prediction.
    offset = torch.tensor([[[0.25, -0.4, 0.1]], [[-1.0, 0.3, 0.0]]])
    torch.testing.assert_close(pred.predict(cloud + offset), out + offset[None], atol=1e-5, rtol=0)


def test_the_template_fit_overfits_one_batch(template):
    net = _net(template)
    pred = TemplateFitPredictor(net, PerceptionStats(0.05))
    g = torch.Generator().manual_seed(1)
    batch = {"points": _clouds(2) / 0.05, "target": torch.randn(2, template.n_vertices, 3, generator=g)}
    losses = overfit_losses(lambda: pred.loss(net, batch), net.parameters(), 200)
    assert np.isfinite(losses).all()
    assert losses[-1] < losses[0] / 10
