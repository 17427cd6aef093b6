"""The mesh-shape measure and loss (models/shape.py) and the decoder's per-vertex code: what lets an
estimate be a mesh rather than clumps of a patch's vertices."""
import numpy as np
import pytest
import torch

from tests.helpers import overfit_losses
from uniclothdiff.models.decoder import VertexDecoder
from uniclothdiff.models.diffusion import NoiseSchedule, diffusion_loss
from uniclothdiff.models.shape import EdgeLengthLoss, edge_ratios, outside_share, rest_lengths


def grid_edges(n: int) -> np.ndarray:
    """The horizontal and vertical edges of an n x n grid (vertex i * n + j)."""
    idx = np.arange(n * n).reshape(n, n)
    return np.concatenate([np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
                           np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)])


def test_edges_at_rest_and_moved_rigidly_are_all_inside(template):
    v = template[0].astype(np.float64)
    edges = grid_edges(10)
    turn = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    for mesh in (v, v @ turn.T + [0.3, -0.1, 0.5]):
        r = edge_ratios(mesh, v, edges)
        assert np.allclose(r, 1.0) and outside_share(r) == 0.0


def test_collapsing_one_vertex_onto_a_neighbour_puts_its_edges_outside(template):
    v = template[0].astype(np.float64)
    edges = grid_edges(10)
    mesh = v.copy()
    mesh[55] = mesh[56]  # an interior vertex collapsed onto its right neighbour
    r = edge_ratios(mesh, v, edges)
    # The collapsed edge has ratio 0; the vertex's other three edges now reach one grid step further
    # (about 2 steps or sqrt(2) steps: above 1.25); the remaining edges are untouched.
    touching = (edges == 55).any(1)
    assert touching.sum() == 4
    assert np.all((r[touching] < 0.5) | (r[touching] > 1.25)) and np.allclose(r[~touching], 1.0)
    assert outside_share(r) == pytest.approx(4 / len(edges))


def test_the_edge_loss_is_zero_at_rest_one_for_a_clump_and_pulls_back_to_rest(template):
    v = template[0].astype(np.float64)
    edges = grid_edges(10)
    loss = EdgeLengthLoss(edges, rest_lengths(v, edges) / 0.1, weight=2.0)  # meshes in units of 0.1 m
    rest = torch.tensor(v / 0.1, dtype=torch.float32)[None]
    assert torch.allclose(loss(rest), torch.zeros(1), atol=1e-10)
    clump = rest.mean(1, keepdim=True).expand_as(rest)  # every vertex on one point: every edge collapsed
    assert loss(clump).item() == pytest.approx(2.0, rel=1e-6)
    doubled = rest * 2.0  # every edge at twice its rest length
    assert loss(doubled).item() == pytest.approx(2.0, rel=1e-5)
    moved = (rest * 0.8).requires_grad_()
    loss(moved).sum().backward()
    assert (moved.grad * (rest - moved)).sum() < 0  # descending the loss moves the shrunken mesh out to rest
    with pytest.raises(ValueError, match="edge_weight"):
        EdgeLengthLoss(edges, rest_lengths(v, edges), weight=-1.0)


def test_the_x0_penalty_is_added_on_the_x0_estimate_weighted_by_abar():
    sched = NoiseSchedule(50, "linear")
    x0 = torch.randn(6, 5, 3)
    perfect = lambda x_t, t: x0  # noqa: E731  an x0 network that is exactly right
    assert diffusion_loss(perfect, sched, x0, torch.Generator().manual_seed(0), "x0") == 0
    seen = []

    def penalty(est):
        seen.append(est)
        return est.square().sum((1, 2))

    g = torch.Generator().manual_seed(1)
    total = diffusion_loss(perfect, sched, x0, g, "x0", x0_penalty=penalty)
    t = torch.randint(0, 50, (6,), generator=torch.Generator().manual_seed(1))
    assert torch.equal(seen[0], x0)
    want = (sched.abar(t, x0).flatten() * x0.square().sum((1, 2))).mean()
    assert torch.allclose(total, want)


@pytest.mark.parametrize("code", [0, 24])
def test_the_vertex_code_lets_the_decoder_separate_the_vertices_of_one_patch(template, code):
    """Tokens and skip features that say nothing of a vertex (zeros: the regression ablation's x = 0 at a
    constant field): without a code every vertex gets the same output; with one, an overfit on one batch
    moves two vertices of one patch apart, to targets that swap them."""
    v, patch, centres = template
    dec = VertexDecoder(16, 8, (64, 64), 3, v, centres, vertex_code=code)
    tokens, skip = torch.zeros(1, len(centres), 16), torch.zeros(1, len(v), 8)
    a, b = [int(i) for i in np.flatnonzero(patch == patch[0])[:2]]
    target = torch.tensor(v)[None].clone()
    target[0, [a, b]] = target[0, [b, a]]
    losses = overfit_losses(lambda: (dec(tokens, skip) - target).square().mean(), dec.parameters(), 600, lr=3e-3)
    out = dec(tokens, skip).detach()[0]
    if code == 0:
        assert torch.allclose(out, out[:1].expand_as(out))  # one output for all: a clump
        return
    assert losses[-1] < 0.02 * losses[0]
    gap = np.linalg.norm(v[a] - v[b])
    assert (out[a] - target[0, a]).norm() < 0.25 * gap and (out[b] - target[0, b]).norm() < 0.25 * gap
