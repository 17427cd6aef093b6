"""Checkpoint selection: the training loop keeps the EMA weights of its best validation.

A Selection follows one key of the loop's validation (lower is better). The loop offers it every
validation's scores with the EMA model; the first strictly lowest finite value wins (the first of equals).
The weights and their {"key", "step", "value"} travel in the checkpoint (checkpoint.BEST_FILE and
state["best"]), so that a resumed run selects exactly what an uninterrupted one does; a checkpoint selected
by another key is refused, and so is one validated at other steps (loop._check_resume: with a selection,
val_every is no longer free to change).
"""
from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Mapping

import torch

from . import checkpoint as ckpt


class Selection:
    """The best validation so far of `key`, and the EMA weights it scored."""

    def __init__(self, key: str):
        self.key = key
        self.best: dict | None = None  # {"key", "step", "value"}
        self.weights: dict[str, torch.Tensor] | None = None

    @classmethod
    def resumed(cls, key: str | None, folder: Path | None, state: dict | None) -> "Selection | None":
        """The selection a checkpoint holds (a fresh one without a checkpoint; None without a key)."""
        if key is None:
            return None
        out = cls(key)
        if state is not None and state.get("best"):
            if state["best"].get("key") != key:
                raise ckpt.CheckpointError(f"{folder} selected by {state['best'].get('key')!r}, this run by {key!r}; "
                                           f"delete the checkpoint to start afresh")
            out.best, out.weights = dict(state["best"]), ckpt.read_best(folder, state)
        return out

    def offer(self, scores: Mapping[str, float], step: int, model: torch.nn.Module) -> None:
        """Keep model's weights if scores[key] is the lowest finite value so far."""
        if self.key not in scores:
            raise KeyError(f"select = {self.key!r}: not among the validation's keys {sorted(scores)}")
        value = float(scores[self.key])
        if math.isfinite(value) and (self.best is None or value < self.best["value"]):
            self.best = {"key": self.key, "step": step, "value": value}
            self.weights = {k: v.detach().clone() for k, v in model.state_dict().items()}

    def chosen(self, model: torch.nn.Module, source: Path) -> torch.nn.Module:
        """A copy of model holding the best weights (model itself if no finite value was offered)."""
        if self.weights is None:
            return model
        out = copy.deepcopy(model)
        ckpt.load_state_strict(out, self.weights, source)
        return out
