"""PerceptionNet and DynamicsNet: shapes, zero output at init, gradient flow and overfitting one batch."""
import pytest
import torch

from uniclothdiff.models.networks import PRESETS, DynamicsNet, PerceptionNet

B, N, H, F = 2, 256, 3, 5


def perception_batch(v, b):
    return (torch.randn(b, v, 3), torch.randint(0, 1000, (b,)).float(), torch.randn(b, N, 3)), torch.randn(b, v, 3)


def dynamics_batch(v, b):
    grasp = torch.zeros(b, v)
    grasp[:, 0] = 1
    inputs = (torch.randn(b, F, v, 3), torch.randint(0, 1000, (b,)).float(), torch.randn(b, H, v, 3), grasp,
              torch.randn(b, F, 3))
    return inputs, torch.randn(b, F, v, 3)


CASES = {"perception": (PerceptionNet, perception_batch), "dynamics": (DynamicsNet, dynamics_batch)}


def build(name, template, b=B):
    cls, batch = CASES[name]
    return cls.from_preset("tiny", *template), batch(len(template[0]), b)


def adam_steps(net, inputs, target, steps, lr=1e-3):
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    # Cosine decay settles the high-lr oscillation so the last loss reflects what was learned.
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    losses = []
    for _ in range(steps):
        loss = (net(*inputs) - target).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
    return losses


@pytest.mark.parametrize("name", CASES)
def test_shape_and_zero_at_init(name, template):
    net, (inputs, target) = build(name, template)
    out = net(*inputs)
    assert out.shape == target.shape and torch.all(out == 0)
    adam_steps(net, inputs, target, 1)
    assert net(*inputs).abs().max() > 0


@pytest.mark.parametrize("name", CASES)
def test_gradients_reach_every_parameter(name, template):
    net, (inputs, target) = build(name, template)
    adam_steps(net, inputs, target, 3)
    missing = [n for n, p in net.named_parameters() if p.grad is None]
    assert not missing
    dead = [n for n, p in net.named_parameters() if p.grad.abs().max() == 0]
    assert not dead


@pytest.mark.parametrize("name", CASES)
def test_overfits_one_batch(name, template):
    # One sample of random targets: 300 (DPM) / 1500 (DDM) values to memorise.
    net, (inputs, target) = build(name, template, b=1)
    losses = adam_steps(net, inputs, target, 300, lr=1e-2)
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])


def test_dynamics_uses_history_and_actions(template):
    net, (inputs, target) = build("dynamics", template)
    adam_steps(net, inputs, target, 5)
    net.eval()
    x, t, hist, grasp, act = inputs
    y = net(*inputs)
    assert not torch.allclose(net(x, t, hist + torch.randn_like(hist), grasp, act), y)
    assert not torch.allclose(net(x, t, hist, grasp, act + 1.0), y)
    # Heights reach the network (the predictor centres positions in x-y only, DynamicsPrior.height).
    assert not torch.allclose(net(x, t, hist + torch.tensor([0.0, 0.0, 0.1]), grasp, act), y)


def test_dynamics_inputs_switch_off(template):
    # With the velocity and vertex-action priors off, the network cannot tell those inputs apart.
    net, (inputs, target) = build("dynamics", template)
    net = DynamicsNet.from_preset("tiny", *template, velocity=False, vertex_action=False, causal=False)
    adam_steps(net, inputs, target, 5)
    net.eval()
    x, t, hist, grasp, act = inputs
    feats = net.frame_features(x, hist, grasp[:, None].expand(-1, F, -1), act)
    assert torch.all(feats[..., 3:6] == 0) and torch.all(feats[..., 7:10] == 0)
    on = DynamicsNet.from_preset("tiny", *template)
    feats = on.frame_features(x, hist, grasp[:, None].expand(-1, F, -1), act)
    # The grasped vertex (0) of a future frame carries its action; the others carry none.
    torch.testing.assert_close(feats[:, H:, 0, 7:10], act)
    assert torch.all(feats[:, H:, 1:, 7:10] == 0)
    torch.testing.assert_close(feats[:, H:, :, 3:6], (hist[:, -1] - hist[:, -2])[:, None].expand(-1, F, -1, -1))


def test_dynamics_is_causal_in_time(template):
    # A future frame sees the history, earlier frames and earlier actions only: a short window predicts
    # exactly the first frames of a long one, whatever the later actions are.
    net, (inputs, target) = build("dynamics", template)
    adam_steps(net, inputs, target, 5, lr=1e-2)
    net.eval()
    x, t, hist, grasp, act = inputs
    later = act.clone()
    later[:, 3:] += 1.0
    full = net(x, t, hist, grasp, act)
    torch.testing.assert_close(net(x[:, :3], t, hist, grasp, act[:, :3]), full[:, :3], atol=1e-5, rtol=0)
    torch.testing.assert_close(net(x, t, hist, grasp, later)[:, :3], full[:, :3], atol=1e-5, rtol=0)
    assert not torch.allclose(net(x, t, hist, grasp, later)[:, 3:], full[:, 3:])


def test_presets_build_at_every_size(template):
    assert PRESETS["paper"]["dim"] == 1408 and PRESETS["paper"]["heads"] == 16
    for name in PRESETS:
        for cls in (PerceptionNet, DynamicsNet):
            assert sum(p.numel() for p in cls.from_preset(name, *template).parameters()) > 0
