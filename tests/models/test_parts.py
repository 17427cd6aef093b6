"""Shapes and defining properties of the model parts."""
import numpy as np
import torch

from uniclothdiff.models.blocks import TemporalAttention, TransformerBlock
from uniclothdiff.models.decoder import VertexDecoder
from uniclothdiff.models.embeddings import FourierActionEmbedding, sincos_3d, timestep_embedding
from uniclothdiff.models.point_encoder import PointCloudEncoder, farthest_point_sample, knn
from uniclothdiff.models.tokenizer import MeshTokenizer


def test_embedding_shapes():
    assert timestep_embedding(torch.tensor([0, 5, 999]), 64).shape == (3, 64)
    assert timestep_embedding(torch.rand(2) * 10, 33).shape == (2, 33)
    e = sincos_3d(torch.rand(4, 7, 3), 32)
    assert e.shape == (4, 7, 32) and torch.all(e[..., 30:] == 0)
    assert not torch.allclose(sincos_3d(torch.zeros(1, 3), 36), sincos_3d(torch.full((1, 3), 0.1), 36))


def test_fourier_action_embedding():
    emb = FourierActionEmbedding(n_freq=8, hidden=(16, 16), out_dim=24)
    assert torch.allclose(emb.freqs, torch.tensor([100.0 ** (d / 8) for d in range(8)]))
    a = torch.rand(2, 5, 3)
    feats = emb.features(a)
    assert feats.shape == (2, 5, 3 + 6 * 8)
    assert torch.equal(feats[..., :3], a)
    assert torch.allclose(feats[..., 3 + 1], torch.sin(2 * np.pi * emb.freqs[1] * a[..., 0]))
    assert emb(a).shape == (2, 5, 24)


def test_tokenizer_shapes(template):
    v, patch, centres = template
    tok = MeshTokenizer(5, 16, 32, v, patch, centres)
    tokens, feats = tok(torch.randn(2, len(v), 5))
    assert tokens.shape == (2, len(centres), 32) and feats.shape == (2, len(v), 16)


def test_tokenizer_invariant_to_vertex_order(template):
    v, patch, centres = template
    tok = MeshTokenizer(4, 16, 32, v, patch, centres)
    x = torch.randn(2, len(v), 4)
    perm = np.random.default_rng(1).permutation(len(v))
    inverse = np.argsort(perm)  # new index of each old vertex
    tok_p = MeshTokenizer(4, 16, 32, v[perm], patch[perm], inverse[centres])
    tok_p.point_mlp.load_state_dict(tok.point_mlp.state_dict())  # weights only; buffers stay permuted
    tok_p.proj.load_state_dict(tok.proj.state_dict())
    a, fa = tok(x)
    b, fb = tok_p(x[:, perm])
    assert torch.allclose(a, b, atol=1e-6, rtol=0)
    assert torch.allclose(fa[:, perm], fb, atol=1e-6, rtol=0)


def test_fps_distinct_and_spread():
    # Four tight clusters far apart: 4 FPS samples must hit one point of each.
    rng = torch.Generator().manual_seed(0)
    corners = torch.tensor([[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 10]])
    pts = (corners[:, None] + 0.01 * torch.randn(4, 50, 3, generator=rng)).reshape(1, 200, 3)
    pts = pts[:, torch.randperm(200, generator=rng)].repeat(2, 1, 1)
    idx = farthest_point_sample(pts, 4)
    assert idx.shape == (2, 4) and idx[0, 0] == 0
    cluster = (pts[0, idx[0]][:, None] - corners[None]).norm(dim=-1).argmin(1)
    assert sorted(cluster.tolist()) == [0, 1, 2, 3]
    idx = farthest_point_sample(torch.rand(3, 100, 3), 30)
    assert all(len(set(row.tolist())) == 30 for row in idx)


def test_knn():
    pts = torch.rand(2, 50, 3)
    idx = knn(pts[:, :5], pts, 4)
    assert idx.shape == (2, 5, 4)
    assert torch.equal(idx[..., 0], torch.arange(5).expand(2, 5))  # each point is its own nearest


def test_point_encoder_shape():
    enc = PointCloudEncoder(n_groups=16, group_size=8, hidden=(16, 32), dim=24, pos_dim=8)
    assert enc(torch.rand(2, 200, 3)).shape == (2, 16, 24)


def test_transformer_block_identity_at_init():
    blk = TransformerBlock(32, 4, cond_dim=24)
    x, c, cond = torch.randn(2, 9, 32), torch.randn(2, 32), torch.randn(2, 5, 24)
    assert torch.allclose(blk(x, c, cond), x, atol=0, rtol=0)
    assert torch.allclose(blk(x, c, None), x, atol=0, rtol=0)
    torch.nn.init.normal_(blk.ada[-1].weight)
    y = blk(x, c, cond)
    assert y.shape == x.shape and not torch.allclose(y, x)


def test_temporal_attention_identity_at_init():
    blk = TemporalAttention(32, 4)
    x, c = torch.randn(2, 8, 6, 32), torch.randn(2, 32)
    assert torch.allclose(blk(x, c), x, atol=0, rtol=0)
    torch.nn.init.normal_(blk.ada[-1].weight)
    y = blk(x, c)
    assert y.shape == x.shape and not torch.allclose(y, x)


def test_temporal_attention_mixes_frames_not_patches():
    blk = TemporalAttention(16, 2)
    torch.nn.init.normal_(blk.ada[-1].weight)
    x, c = torch.randn(1, 4, 3, 16), torch.randn(1, 16)
    y = blk(x, c)
    x2 = x.clone()
    x2[:, 1, 0] += 1.0  # perturb patch 0 of frame 1
    d = (blk(x2, c) - y).abs().sum(-1)[0]  # (T, P)
    assert torch.all(d[:, 0] > 0) and torch.all(d[:, 1:] == 0)


def test_decoder_weights_and_constant_field(template):
    v, patch, centres = template
    dec = VertexDecoder(32, 16, (32, 16), 3, v, centres, k=3)
    w = dec.weight
    assert dec.nbr.shape == (len(v), 3) and torch.allclose(w.sum(-1), torch.ones(len(v)), atol=1e-6)
    assert torch.all(w >= 0)
    assert torch.equal(dec.nbr[centres, 0], torch.arange(len(centres)))  # a centre vertex is its own nearest
    assert torch.equal(w[centres], torch.tensor([1.0, 0, 0]).expand(len(centres), 3))
    const = torch.randn(2, 1, 32).expand(2, len(centres), 32)
    assert torch.allclose(dec.interpolate(const), const[:, :1].expand(2, len(v), 32), atol=1e-6, rtol=0)
    out = dec(torch.randn(2, len(centres), 32), torch.randn(2, len(v), 16))
    assert out.shape == (2, len(v), 3) and torch.all(out == 0)
