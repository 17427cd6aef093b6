"""The training loop keeps the checkpoint its validation scores best (train(select=...), train/selection.py),
and a resumed run selects exactly what an uninterrupted one does."""
from __future__ import annotations

import shutil

import pytest
import torch

import train_helpers as h
from uniclothdiff.train.checkpoint import BEST_FILE, CheckpointError
from uniclothdiff.train.loop import train

# A validation whose best is at step 20 of 40 (checkpoints every 10): the score is the step's distance to
# 20 plus the model's real validation MSE, so that it depends on the weights scored as well.


class Scores:
    def __init__(self):
        self.calls, self.seen = 0, {}

    def __call__(self, model):
        self.calls += 1
        step = 10 * self.calls
        ema = {k: v.clone() for k, v in model.state_dict().items()}
        self.seen[step] = ema
        return {"mse": h.val_mse(model)["mse"], "score": abs(step - 20) + h.val_mse(model)["mse"]}


def _equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_selected_model_is_the_ema_of_the_best_validation(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = h.config(steps=40, checkpoint_every=10, val_every=10)
    scores = Scores()
    res = train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "out", val_fn=scores, select="score")
    assert scores.calls == 4 and res.selected["step"] == 20
    assert res.selected["value"] == pytest.approx(h.val_mse(res.model)["mse"])
    assert _equal(res.model.state_dict(), scores.seen[20])
    assert not _equal(scores.seen[20], scores.seen[40])  # the last EMA is another model
    # Without select the loop gives the last EMA, as before.
    last = train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "plain", val_fn=Scores())
    assert last.selected is None and _equal(last.model.state_dict(), scores.seen[40])
    assert (tmp_path / "out" / "checkpoint" / BEST_FILE).is_file()
    assert not (tmp_path / "plain" / "checkpoint" / BEST_FILE).exists()


def test_a_resumed_run_selects_what_an_uninterrupted_one_does(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = h.config(steps=40, checkpoint_every=10, val_every=10)
    ref = train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "ref", val_fn=Scores(), select="score")

    cut = Scores()
    train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "cut", val_fn=cut, stop_after=30, select="score")
    rest = Scores()
    rest.calls = 3  # the resumed run validates at step 40 only
    res = train(h.make_model(seed=7), h.Regression(), h.mse, cfg, tmp_path / "cut", val_fn=rest, select="score")
    assert res.resumed_from == 30 and rest.calls == 4
    assert res.selected == ref.selected and res.selected["step"] == 20
    assert _equal(res.model.state_dict(), ref.model.state_dict())


def test_no_finite_score_keeps_the_last_weights_and_an_unknown_key_is_an_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = h.config(steps=20, checkpoint_every=10, val_every=10)
    res = train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "nan",
                val_fn=lambda m: {"score": float("nan")}, select="score")
    plain = train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "plain")
    assert res.selected is None and _equal(res.model.state_dict(), plain.model.state_dict())
    with pytest.raises(KeyError, match="select = 'loss'"):
        train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "key", val_fn=lambda m: {"score": 1.0},
              select="loss")
    with pytest.raises(ValueError, match="select needs a val_fn"):
        train(h.make_model(), h.Regression(), h.mse, cfg, tmp_path / "none", select="score")


def test_a_checkpoint_that_lost_its_best_weights_is_not_resumed_silently(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = h.config(steps=40, checkpoint_every=10, val_every=10)
    out = tmp_path / "out"
    train(h.make_model(), h.Regression(), h.mse, cfg, out, val_fn=Scores(), stop_after=20, select="score")
    (out / "checkpoint" / BEST_FILE).unlink()
    with pytest.raises(CheckpointError, match=BEST_FILE):
        train(h.make_model(), h.Regression(), h.mse, cfg, out, val_fn=Scores(), select="score")
    shutil.rmtree(out)


def test_a_resume_under_another_selection_key_or_validation_cadence_is_refused(tmp_path, monkeypatch):
    """What chooses the checkpoint is part of the run: a checkpoint selected by one key, or validated every
    10 steps, does not resume a run that selects by another key or validates every 5."""
    monkeypatch.chdir(tmp_path)
    cfg = h.config(steps=40, checkpoint_every=10, val_every=10)
    out = tmp_path / "out"
    train(h.make_model(), h.Regression(), h.mse, cfg, out, val_fn=Scores(), stop_after=20, select="score")
    with pytest.raises(CheckpointError, match="selected by 'score', this run by 'mse'"):
        train(h.make_model(), h.Regression(), h.mse, cfg, out, val_fn=Scores(), select="mse")
    with pytest.raises(CheckpointError, match="val_every: 10 -> 5"):
        train(h.make_model(), h.Regression(), h.mse, h.config(steps=40, checkpoint_every=10, val_every=5), out,
              val_fn=Scores(), select="score")
    # Without a selection the cadence is free, as before.
    plain = tmp_path / "plain"
    train(h.make_model(), h.Regression(), h.mse, cfg, plain, val_fn=Scores(), stop_after=20)
    res = train(h.make_model(), h.Regression(), h.mse, h.config(steps=40, checkpoint_every=10, val_every=5), plain,
                val_fn=Scores())
    assert res.resumed_from == 20
