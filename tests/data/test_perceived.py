"""Perceived-input training windows: the history carries a DPM error history, the first target starts from
the perceived last frame, so the true future is what a model is asked for."""
import numpy as np
import pytest
import torch

from helpers import PLAIN_PRIOR

from uniclothdiff.data.datasets import DynamicsWindows
from uniclothdiff.data.episodes import Episode
from uniclothdiff.data.perceived import PerceivedErrors

V, T, H, F = 7, 8, 3, 2


def episode():
    rng = np.random.default_rng(0)
    pos = (np.cumsum(rng.normal(0, 0.004, (T + 1, V, 3)), axis=0) + [0.1, -0.05, 0.02]).astype(np.float32)
    return Episode(positions=pos, actions=rng.normal(0, 0.01, (T, 3)).astype(np.float32),
                   grasp=np.full(T, -1), ee_positions=pos[:, 0], rigid_geometry=np.zeros((T + 1, 1, 11)),
                   garment="cloth", seed=0, index=0, strategy="directional", split="train")


def collate(ds):
    items = [ds[i] for i in range(len(ds))]
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


@pytest.mark.parametrize("height", [True, False])
def test_a_perceived_window_asks_for_the_true_future_from_the_perceived_last_frame(height):
    prior = PLAIN_PRIOR if height else PLAIN_PRIOR.__class__(**{**PLAIN_PRIOR.__dict__, "height": False})
    ds = DynamicsWindows([episode()], H, F, prior=prior)
    errors = np.random.default_rng(1).normal(0, 0.02, (4, H, V, 3)).astype(np.float32)
    perceived = PerceivedErrors(errors, 1.0, height)
    ds.use_perceived(perceived)
    s = ds.stats
    clean = collate(ds)
    noisy = ds.augment_batch(clean, torch.Generator().manual_seed(0))
    std, mean = torch.as_tensor(s.disp_std, dtype=torch.float32), torch.as_tensor(s.disp_mean, dtype=torch.float32)
    # Each window got one of the pool's error histories, less its last frame's centroid shift (x-y only with heights).
    added = (noisy["history"] - clean["history"]) * s.pos_scale  # (B, H, V, 3) m
    shift = errors[:, -1].mean(axis=1)
    if height:
        shift[:, 2] = 0.0
    candidates = errors[None] - shift[None, :, None, None]
    assert all(min(np.abs(a.numpy() - c).max() for c in candidates[0]) < 1e-6 for a in added)
    # The perceived last frame plus the first target is the true next state; later targets are unchanged.
    drawn = added[:, -1] + torch.as_tensor(shift[[int(np.argmin([np.abs(a.numpy() - c).max() for c in candidates[0]]))
                                                  for a in added]])[:, None]  # the error itself
    true_next = clean["history"][:, -1] * s.pos_scale + clean["target"][:, 0] * std + mean
    from_perceived = (clean["history"][:, -1] * s.pos_scale + drawn) + noisy["target"][:, 0] * std + mean
    torch.testing.assert_close(from_perceived, true_next, atol=1e-6, rtol=0)
    torch.testing.assert_close(noisy["target"][:, 1:], clean["target"][:, 1:])
    # The clip range holds the moved first targets.
    assert (noisy["target"].amin((0, 1, 2)).numpy() >= s.target_lo - 1e-5).all()
    assert (noisy["target"].amax((0, 1, 2)).numpy() <= s.target_hi + 1e-5).all()


def test_share_zero_leaves_the_windows_alone_and_the_share_is_checked():
    ds = DynamicsWindows([episode()], H, F, prior=PLAIN_PRIOR)
    before = ds.stats
    ds.use_perceived(PerceivedErrors(np.zeros((1, H, V, 3), np.float32), 0.0, True))
    batch = collate(ds)
    assert ds.augment_batch(batch) is batch and ds.stats is before
    with pytest.raises(ValueError, match=r"perceived_share = 1.5: must be in \[0, 1\]"):
        PerceivedErrors(np.zeros((1, H, V, 3), np.float32), 1.5, True)


def test_a_share_of_the_windows_is_perceived():
    ds = DynamicsWindows([episode()] * 50, H, F, prior=PLAIN_PRIOR)
    ds.use_perceived(PerceivedErrors(np.full((2, H, V, 3), 0.01, np.float32), 0.3, True))
    batch = collate(ds)
    out = ds.augment_batch(batch, torch.Generator().manual_seed(0))
    changed = (out["history"] != batch["history"]).flatten(1).any(1).float().mean()
    assert 0.2 < float(changed) < 0.4
