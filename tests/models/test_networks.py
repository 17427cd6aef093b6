"""PerceptionNet and DynamicsNet: shapes, zero output at init, gradient flow and overfitting one batch."""
import pytest
import torch

from uniclothdiff.models import PRESETS, DynamicsNet, PerceptionNet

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
    # Translating the whole history leaves the prediction unchanged: inputs are relative to its centroid.
    shifted = net(x, t, hist + torch.tensor([0.3, -0.2, 0.1]), grasp, act)
    assert torch.allclose(shifted, y, atol=1e-5)


def test_presets_build_at_every_size(template):
    assert PRESETS["paper"]["dim"] == 1408 and PRESETS["paper"]["heads"] == 16
    for name in PRESETS:
        for cls in (PerceptionNet, DynamicsNet):
            assert sum(p.numel() for p in cls.from_preset(name, *template).parameters()) > 0
