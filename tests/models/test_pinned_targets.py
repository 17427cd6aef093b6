"""Vertices the prior pins to the action (pin_grasp) are told, not predicted: out of the DDM's and the
Transformer's loss, out of the clip statistics, and given to the sampler as known values."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from helpers import PLAIN_PRIOR

from uniclothdiff.data.datasets import DynamicsStats, DynamicsWindows
from uniclothdiff.data.episodes import Episode
from uniclothdiff.models.networks import DynamicsNet
from uniclothdiff.models.predictors import Diffusion, DynamicsPredictor, Regression

H, F = 3, 4
STATS = DynamicsStats(np.zeros(3), np.full(3, 0.01), np.full(3, 0.02), 0.05, np.full(3, -2.0), np.full(3, 2.0))
OBJECTIVES = {"diffusion": lambda: Diffusion(steps=50, schedule="linear", prediction="x0", weighting="uniform",
                                             sample_steps=5, eta=1.0),
              "regression": lambda: Regression("mse")}


def predictor(template, variant, prior=PLAIN_PRIOR):
    torch.manual_seed(0)
    net = DynamicsNet.from_preset("tiny", *template, n_history=H, n_future=F)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    return DynamicsPredictor(net, OBJECTIVES[variant](), STATS, hand_radius_m=0.0, prior=prior, history_noise_m=0.0)


def batch(v, b=3):
    g = torch.Generator().manual_seed(3)
    mask = torch.zeros(b, F, v)
    mask[:, :, 4] = 1.0
    mask[1, 2:] = 0.0  # released mid-window
    return {"history": torch.randn(b, H, v, 3, generator=g), "grasp_mask": mask,
            "actions": torch.randn(b, F, 3, generator=g), "target": torch.randn(b, F, v, 3, generator=g)}


@pytest.mark.parametrize("variant", ["diffusion", "regression"])
@pytest.mark.parametrize("residual", [False, True])
def test_a_grasped_vertex_target_does_not_change_the_loss(template, variant, residual):
    p = predictor(template, variant, replace(PLAIN_PRIOR, residual_velocity=residual))
    b = batch(len(template[0]))
    loss = lambda bt: p.loss(p.net, bt, torch.Generator().manual_seed(5))  # noqa: E731
    base = loss(b)
    moved = {**b, "target": b["target"].clone()}
    moved["target"][0, :, 4] += 7.0  # the grasped vertex of item 0
    moved["target"][1, :2, 4] -= 3.0  # item 1's, while it is held
    assert torch.equal(loss(moved), base)
    released = {**b, "target": b["target"].clone()}
    released["target"][1, 3, 4] += 3.0  # item 1's vertex after the release is predicted again
    assert not torch.equal(loss(released), base)
    other = {**b, "target": b["target"].clone()}
    other["target"][0, :, 9] += 1.0  # a free vertex counts
    assert not torch.equal(loss(other), base)


def test_without_pinning_the_grasped_vertex_is_in_the_loss(template):
    p = predictor(template, "regression", replace(PLAIN_PRIOR, pin_grasp=False))
    b = batch(len(template[0]))
    moved = {**b, "target": b["target"].clone()}
    moved["target"][0, :, 4] += 7.0
    assert not torch.equal(p.loss(p.net, moved), p.loss(p.net, b))


def test_the_sampler_is_given_the_pinned_targets(template):
    """The diffusion sampler's x0 on a pinned vertex is the action's step: what the pin writes afterwards."""
    p = predictor(template, "diffusion")
    v = len(template[0])
    b = batch(v, b=2)
    hist, mask, acts = b["history"], b["grasp_mask"], b["actions"]
    pinned, known = p._pinned(hist, mask, acts)
    lo, hi = p._clip(pinned, known, copies=2)
    assert lo.shape == (4, F, v, 3) and torch.equal(lo[:, :, 4][pinned[:, :, 4, 0].repeat(2, 1)],
                                                    hi[:, :, 4][pinned[:, :, 4, 0].repeat(2, 1)])
    step = acts * torch.as_tensor(STATS.action_std, dtype=acts.dtype)
    torch.testing.assert_close(known[0, :, 4], (step[0] - 0.0) / 0.01)
    free = ~pinned.repeat(2, 1, 1, 1).expand_as(lo)
    torch.testing.assert_close(lo[free], torch.full_like(lo[free], -2.4))  # the stats' range +-2, plus 10% of 4
    torch.testing.assert_close(hi[free], torch.full_like(hi[free], 2.4))


def test_clip_statistics_leave_out_grasped_vertices():
    """A grasped vertex moving 10 cm per step widens no clip range; the same motion of a free vertex does."""
    v, t = 6, 5
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(0, 0.001, (t + 1, v, 3)), axis=0)
    pos[1:, 0] = pos[0, 0] + np.arange(1, t + 1)[:, None] * np.array([0.1, 0.0, 0.0])  # vertex 0 held, dragged
    ep = lambda grasp: Episode(positions=pos, actions=np.tile([0.1, 0.0, 0.0], (t, 1)), grasp=np.asarray(grasp),  # noqa: E731
                               ee_positions=pos[:, 0],
                               rigid_geometry=np.zeros((t + 1, 1, 11)), garment="cloth", seed=0, index=0,
                               strategy="directional", split="train")
    held = DynamicsWindows([ep([0] * t)], 2, 2, prior=PLAIN_PRIOR).stats
    loose = DynamicsWindows([ep([-1] * t)], 2, 2, prior=PLAIN_PRIOR).stats
    unpinned = DynamicsWindows([ep([0] * t)], 2, 2, prior=replace(PLAIN_PRIOR, pin_grasp=False)).stats
    assert held.target_hi[0] < 1.0 < loose.target_hi[0]
    assert unpinned.target_hi[0] == loose.target_hi[0]
    np.testing.assert_array_equal(held.disp_std, loose.disp_std)  # normalisation is unchanged
