"""The DDM's history cache: a history encoded once gives exactly what the full network computes from
every frame, at any t and for any actions, and the predictor's cached and uncached paths draw the same
samples for the same noise."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from helpers import PLAIN_PRIOR

from uniclothdiff.data.datasets import DynamicsStats
from uniclothdiff.models.networks import DynamicsNet
from uniclothdiff.models.predictors import Diffusion, DynamicsPredictor

H, F = 3, 5


def trained_like(template, **kw):
    """A tiny DDM with every weight random: at init its zero gates would hide any difference."""
    net = DynamicsNet.from_preset("tiny", *template, **kw)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn_like(p) * 0.1)
    return net.eval()


def inputs(v, b=4, f=F):
    grasp = torch.zeros(b, f, v)
    grasp[:, :, 0] = 1
    grasp[1, 2:, 0], grasp[1, 2:, 5] = 0, 1  # a regrasp mid-window
    return torch.randn(b, f, v, 3), torch.randn(b, H, v, 3), grasp, torch.randn(b, f, 3)


@torch.no_grad()
def test_cached_forward_matches_every_frame(template):
    net = trained_like(template)
    x, hist, grasp, act = inputs(len(template[0]))
    t = torch.tensor([0.0, 10.0, 500.0, 999.0])
    full = net(x, t, hist, grasp, act)
    assert full.abs().max() > 1e-2  # the network is not trivially zero
    torch.testing.assert_close(net.forward_cached(x, t, net.prepare(hist, grasp, act)), full, atol=1e-5, rtol=0)
    # Items sharing a history read one encoding; a shorter window reads the same history.
    rows = torch.tensor([1, 0, 1, 1])
    shared = hist[rows]
    cache = net.prepare(hist[:2], grasp[:, :3], act[:, :3], rows)
    torch.testing.assert_close(net.forward_cached(x[:, :3], t, cache), net(x[:, :3], t, shared, grasp[:, :3],
                                                                            act[:, :3]), atol=1e-5, rtol=0)


@torch.no_grad()
def test_history_encoding_holds_for_any_t_actions_and_grasp(template):
    net = trained_like(template)
    x, hist, grasp, act = inputs(len(template[0]))
    keys = net.encode_history(hist)  # once, then reused below
    other_grasp = torch.zeros_like(grasp)
    other_grasp[:, :, 7] = 1
    for t_value in (0.0, 400.0, 999.0):
        t = torch.full((len(x),), t_value)
        for a, g in ((act, grasp), (act + 1.0, grasp), (-act, other_grasp)):
            cache = replace(net.prepare(hist, g, a), keys=keys)
            torch.testing.assert_close(net.forward_cached(x, t, cache), net(x, t, hist, g, a), atol=1e-5, rtol=0)
    # The encoding is the history's: another history's gives another prediction.
    wrong = replace(net.prepare(hist, grasp, act), keys=net.encode_history(hist.flip(0)))
    assert (net.forward_cached(x, t, wrong) - net(x, t, hist, grasp, act)).abs().max() > 1e-4


def test_non_causal_network_has_no_history_cache(template):
    with pytest.raises(ValueError, match="non-causal"):
        trained_like(template, causal=False).encode_history(torch.zeros(1, H, len(template[0]), 3))


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_predictor_cached_and_uncached_give_the_same_samples(template, eta):
    v = len(template[0])
    stats = DynamicsStats(np.zeros(3), np.full(3, 0.01), np.full(3, 0.02), 0.05)
    recipe = Diffusion(steps=50, schedule="cosine", prediction="eps", weighting="uniform", sample_steps=10, eta=eta)
    ddm = DynamicsPredictor(trained_like(template), recipe, stats, hand_radius_m=0.0, prior=PLAIN_PRIOR,
                            history_noise_m=0.0)
    g = torch.Generator().manual_seed(1)
    # A CEM population: six candidates on one history, two on another.
    hist = torch.randn(2, H, v, 3, generator=g) * 0.05
    hist = hist[torch.tensor([0, 0, 0, 1, 0, 0, 1, 0])]
    grasp = torch.zeros(8, F, dtype=torch.long)
    acts = torch.randn(8, F, 3, generator=g) * 0.02
    out = {}
    for cached in (True, False):
        ddm.cache_history = cached
        out[cached] = ddm.predict(hist, grasp, acts, samples=2, generator=torch.Generator().manual_seed(7))
    assert out[True].shape == (2, 8, F, v, 3)
    assert not torch.allclose(out[True][:, 0], out[True][:, 1])  # candidates differ, so rows are not mixed up
    torch.testing.assert_close(out[True], out[False], atol=1e-5, rtol=0)


@torch.no_grad()
def test_inference_kernels_match_the_training_path(template):
    """The cached path's kernels: the pool's gather + max, the plain attention over keys and values made
    once (with a mask, in the transposed layout), the blend in one baddbmm."""
    net = trained_like(template)
    tok = net.tokenizer
    assert tok.members is not None and (tok.members.shape[1] > torch.bincount(tok.patch_of_vertex).min())  # padded
    h = torch.randn(3, len(template[0]), tok.point_mlp[0][0].out_features)
    for a, b in zip(tok._pool(h, gather=True), tok._pool(h)):
        torch.testing.assert_close(a, b, atol=0, rtol=0)  # a max of the same values: exact
    attn = net.spatial[0].cross
    x, cond = torch.randn(4, 7, attn.q.in_features), torch.randn(4, 6, attn.kv.in_features)
    mask = torch.rand(7, 6) > 0.5
    mask[:, 0] = True
    torch.testing.assert_close(attn.attend(x, *attn.keys_values(cond), mask), attn(x, cond, mask), atol=1e-5, rtol=0)
    dec = net.decoder
    tokens, skip = torch.randn(3, tok.n_patches, dec.mlp[0].in_features - h.shape[-1]), h
    torch.testing.assert_close(dec.forward_blend_last(tokens, skip), dec(tokens, skip), atol=1e-5, rtol=0)
