"""Particle GNN baseline: graph construction, rollout frame and pinning, training signal, determinism."""
import numpy as np
import pytest
import torch
from helpers import PLAIN_PRIOR, overfit_losses

from uniclothdiff.assets import build_template
from uniclothdiff.baselines.gnn import GNNPredictor, GNNWindows, ParticleGNN
from uniclothdiff.config import SquareSpec
from uniclothdiff.data.datasets import DynamicsStats

DISP_MEAN = np.array([0.001, -0.002, 0.0005])  # m per step: nonzero, so "moves by the mean" is visible
STATS = DynamicsStats(DISP_MEAN, np.full(3, 0.01), np.full(3, 0.02), 0.05)


@pytest.fixture(scope="module")
def template():
    return build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)


def _net(template, history=3, seed=0, **kw):
    torch.manual_seed(seed)
    kw = {"n_particles": 20, "radius": 0.8, "topk": 5, "hidden": 32, "message_steps": 2, **kw}
    return ParticleGNN(template.vertices, history=history,
                       vel_scale=np.asarray(STATS.disp_std) / STATS.pos_scale, **{"prior": PLAIN_PRIOR, **kw})


def _world_history(template, b, h, seed=0):
    """(B, H, V, 3) m: the flat template moving a little each frame, off the origin."""
    g = torch.Generator().manual_seed(seed)
    base = torch.tensor(template.vertices, dtype=torch.float32) + torch.tensor([0.3, -0.1, 0.01])
    vel = 0.005 * torch.randn(b, 1, template.n_vertices, 3, generator=g)
    return base[None, None] + torch.arange(h, dtype=torch.float32)[None, :, None, None] * vel


def _randomise_decoder(net):
    """Leave the zero initialisation so that the network's output depends on its inputs."""
    torch.nn.init.normal_(net.decoder[-1].weight, std=0.1)
    torch.nn.init.normal_(net.decoder[-1].bias, std=0.1)


def test_forward_and_rollout_shapes(template):
    net = _net(template)
    _randomise_decoder(net)
    b, n, v = 2, net.n_particles, template.n_vertices
    hist = torch.randn(b, 3, n + 1, 3)
    out = net(hist, torch.zeros(b, n + 1), torch.tensor([True, False]), torch.randn(b, 3))
    assert out.shape == (b, n + 1, 3) and torch.isfinite(out).all()

    pred = GNNPredictor(net, STATS, 0.0, PLAIN_PRIOR)
    for h in (1, 3, 4):  # shorter than, equal to and longer than the net's history
        world = _world_history(template, b, h)
        grasp = torch.tensor([[5] * 4, [-1, 9, 9, -1]])
        x = pred.rollout(world, grasp, 0.02 * torch.randn(b, 4, 3))
        assert x.shape == (1, b, 4, v, 3) and torch.isfinite(x).all()
    # predict: one grasp vertex per window, the same as a rollout with that vertex at every step.
    acts = 0.02 * torch.randn(b, 5, 3)
    p = pred.predict(world, [5, 9], acts)
    assert p.shape == (1, b, 5, v, 3)
    torch.testing.assert_close(p, pred.rollout(world, torch.tensor([[5] * 5, [9] * 5]), acts), atol=0, rtol=0)


def test_edges_are_topk_within_the_radius_without_self_or_inactive_tool_edges(template):
    net = _net(template, topk=4)
    g = torch.Generator().manual_seed(0)
    b, m = 3, net.n_particles + 1
    x = 2.0 * torch.rand(b, m, 3, generator=g)  # a 2-unit cube: some pairs inside the 0.8 radius, many out
    x[:, -1] = x[:, 0] + 0.1  # the tool sits by particle 0, so it is a neighbour when active
    active = torch.tensor([True, False, True])
    send, valid = net.edges(x, active)
    assert send.shape == valid.shape == (b, m, net.topk)
    rows = torch.arange(b)[:, None, None]
    dist = (x[:, :, None] - x[rows, send]).norm(dim=-1)
    assert (dist[valid] <= net.radius + 1e-6).all()
    receiver = torch.arange(m)[None, :, None].expand_as(send)
    assert not (valid & (send == receiver)).any()
    # Senders of one receiver are distinct.
    for i in range(b):
        for j in range(m):
            s = send[i, j][valid[i, j]]
            assert len(s.unique()) == len(s)
    # The tool sends no valid edge while it holds nothing, and does send one to its neighbour when active.
    assert not (valid[1] & (send[1] == m - 1)).any()
    assert (valid[0] & (send[0] == m - 1)).any() and (valid[2] & (send[2] == m - 1)).any()
    # The valid senders are exactly the k nearest others within the radius (brute force).
    for i in range(b):
        d = torch.cdist(x[i], x[i])
        d.fill_diagonal_(float("inf"))
        if not active[i]:
            d[:, -1] = float("inf")
        for j in range(m):
            near = torch.argsort(d[j])[:net.topk]
            expect = set(near[d[j, near] <= net.radius].tolist())
            assert set(send[i, j][valid[i, j]].tolist()) == expect


def test_at_initialisation_the_cloth_moves_by_the_mean_and_the_grasped_vertex_by_the_action(template):
    net = _net(template)  # zero decoder: every free particle predicts the mean displacement
    pred = GNNPredictor(net, STATS, 0.0, PLAIN_PRIOR)
    b, t = 3, 4
    world = _world_history(template, b, 3)
    # Batch 0 grasps a particle vertex, batch 1 a vertex that is not a particle, batch 2 nothing.
    non_particle = next(i for i in range(template.n_vertices) if i not in set(net.particles.tolist()))
    gv = [int(net.particles[6]), non_particle, -1]
    grasp = torch.tensor(gv)[:, None].expand(b, t)
    acts = 0.02 * torch.randn(b, t, 3, generator=torch.Generator().manual_seed(1))
    x = pred.rollout(world, grasp, acts)[0]  # (B, T, V, 3)
    last = world[:, -1]
    steps = torch.arange(1, t + 1, dtype=torch.float32)[:, None, None]
    mean_path = last[:, None] + steps * torch.tensor(DISP_MEAN, dtype=torch.float32)
    for i, v in enumerate(gv):
        if v < 0:
            torch.testing.assert_close(x[i], mean_path[i], atol=1e-5, rtol=0)
            continue
        # The grasped vertex follows the actions exactly.
        torch.testing.assert_close(x[i, :, v], last[i, v] + torch.cumsum(acts[i], 0), atol=1e-5, rtol=0)
        # Vertices that do not interpolate from the driven particle move by the mean displacement.
        driven = int(net.nearest[v])
        # So does the particle standing in for it (the driven particle), wherever it sits.
        pv = int(net.particles[driven])
        torch.testing.assert_close(x[i, :, pv], last[i, pv] + torch.cumsum(acts[i], 0), atol=1e-5, rtol=0)
        free = ~((net.nbr == driven) & (net.weight > 0)).any(-1)
        free[v] = False
        assert free.sum() > template.n_vertices // 2
        torch.testing.assert_close(x[i][:, free], mean_path[i][:, free], atol=1e-5, rtol=0)


def _learnable_batch(net, template, b=2, h=3, k=4):
    """A GNNWindows-style batch whose target is learnable: every vertex keeps its last velocity
    (a function of the history), and the grasped (particle) vertex moves by the action."""
    g = torch.Generator().manual_seed(0)
    s = STATS
    base = torch.tensor(template.vertices, dtype=torch.float32) / s.pos_scale
    vel_m = 0.01 * torch.randn(b, 1, template.n_vertices, 3, generator=g)
    hist = base[None, None] + torch.arange(h, dtype=torch.float32)[None, :, None, None] * vel_m / s.pos_scale
    mean = torch.tensor(s.disp_mean, dtype=torch.float32)
    std = torch.tensor(s.disp_std, dtype=torch.float32)
    target = ((vel_m - mean) / std).expand(b, k, -1, -1).clone()
    gv = net.particles[torch.tensor([3, 7])[:b]]
    acts = torch.randn(b, k, 3, generator=g)
    for i in range(b):  # consistent with the pinned particle, which ignores the network
        target[i, :, gv[i]] = (acts[i] * torch.tensor(s.action_std, dtype=torch.float32) - mean) / std
    return {"history": hist, "grasp": gv[:, None].expand(b, k).clone(), "actions": acts, "target": target}


def test_the_gnn_overfits_one_batch(template):
    net = _net(template)
    pred = GNNPredictor(net, STATS, 0.0, PLAIN_PRIOR)
    batch = _learnable_batch(net, template)
    losses = overfit_losses(lambda: pred.loss(net, batch), net.parameters(), 150)
    assert np.isfinite(losses).all()
    assert losses[-1] < losses[0] / 10


def test_the_perfect_prediction_has_zero_loss(template):
    """The loss's rebuilt ground truth is the GNNWindows target summed onto the last frame."""
    net = _net(template)
    pred = GNNPredictor(net, STATS, 0.0, PLAIN_PRIOR)
    batch = _learnable_batch(net, template)
    # With the zero decoder every free particle moves by the mean: a target of zero (in disp_std units)
    # everywhere but on the grasped particle, which the batch already makes consistent with the action.
    gv = batch["grasp"][:, 0]
    target = torch.zeros_like(batch["target"])
    for i in range(len(gv)):
        target[i, :, gv[i]] = batch["target"][i, :, gv[i]]
    assert pred.loss(net, {**batch, "target": target}).item() < 1e-10


def test_gnn_windows_items_agree_with_the_predictor(template):
    """A GNNWindows item, un-normalised as the loss does, gives back the episode's future frames."""
    from types import SimpleNamespace

    rng = np.random.default_rng(0)
    t, v = 6, template.n_vertices
    pos = (template.vertices[None] + np.cumsum(0.01 * rng.standard_normal((t + 1, v, 3)), 0)).astype(np.float32)
    ep = SimpleNamespace(positions=pos, actions=(0.02 * rng.standard_normal((t, 3))).astype(np.float32),
                         grasp=np.array([4, 4, 4, -1, 9, 9]), n_steps=t)
    ds = GNNWindows([ep], history=2, future=3, stats=STATS, prior=PLAIN_PRIOR)
    assert len(ds) == t - (2 - 1 + 3) + 1
    item = ds[1]  # history frames 1..2, futures 3..5, actions 2..4
    assert item["history"].shape == (2, v, 3) and item["target"].shape == (3, v, 3)
    assert item["grasp"].tolist() == [4, -1, 9] and item["grasp"].dtype == torch.long
    np.testing.assert_allclose(item["actions"].numpy() * STATS.action_std, ep.actions[2:5], atol=1e-6)
    s = STATS
    centre = np.r_[pos[2, :, :2].mean(axis=0), 0.0]
    np.testing.assert_allclose(item["history"].numpy(), (pos[1:3] - centre) / s.pos_scale, atol=1e-5)
    true = item["history"][-1:] + torch.cumsum(item["target"] * torch.tensor(s.disp_std / s.pos_scale, dtype=torch.float32)
                                               + torch.tensor(s.disp_mean / s.pos_scale, dtype=torch.float32), 0)
    np.testing.assert_allclose(true.numpy() * s.pos_scale + centre, pos[3:6], atol=1e-5)
    # The predictor's world-frame normalisation is the dataset's.
    hist, acts, _ = GNNPredictor(_net(template), s, 0.0, PLAIN_PRIOR)._normalise(torch.from_numpy(pos[None, 1:3]),
                                                                 torch.from_numpy(ep.actions[None, 2:5]))
    torch.testing.assert_close(hist[0], item["history"], atol=1e-5, rtol=0)
    torch.testing.assert_close(acts[0], item["actions"], atol=1e-5, rtol=0)


def test_rollouts_are_deterministic(template):
    net = _net(template)
    _randomise_decoder(net)
    pred = GNNPredictor(net, STATS, 0.03, PLAIN_PRIOR)
    world = _world_history(template, 2, 3)
    grasp = torch.tensor([[5, 5, 5], [-1, 9, 9]])
    acts = 0.02 * torch.randn(2, 3, 3, generator=torch.Generator().manual_seed(2))
    a = pred.rollout(world, grasp, acts)
    b = pred.rollout(world, grasp, acts)
    assert torch.equal(a, b)
    # ...and a freshly built net from the same seed predicts the same.
    net2 = _net(template)
    net2.load_state_dict(net.state_dict())
    assert torch.equal(a, GNNPredictor(net2, STATS, 0.03, PLAIN_PRIOR).rollout(world, grasp, acts))
