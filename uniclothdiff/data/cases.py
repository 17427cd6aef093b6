"""Held-out rollout cases: which frames of which episodes a dynamics model is scored on.

One protocol for the test and the validation: every episode is rolled out from frame history-1 over a
horizon shared by all, the requested one capped by the shortest episode's room. The evaluate stage scores
the test split's cases (evaluation/dynamics.py); every dynamics train stage validates on the validation
split's cases at the test's horizon (kinds/perceived.rollout_validation, train/fitting.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Case:
    """One held-out rollout: history frames up to `start`, then `horizon` actions."""

    episode: object  # data.episodes.Episode
    start: int
    horizon: int

    @property
    def grasp(self) -> np.ndarray:
        return self.episode.grasp[self.start:self.start + self.horizon]

    @property
    def actions(self) -> np.ndarray:
        return self.episode.actions[self.start:self.start + self.horizon]

    @property
    def truth(self) -> np.ndarray:
        return self.episode.positions[self.start + 1:self.start + 1 + self.horizon]


def room(episodes, history: int) -> int:
    """Actions the shortest of the episodes has after frame history-1 (< 1: too short for the history)."""
    return min(e.n_steps for e in episodes) - (history - 1)


def make_cases(episodes, history: int, horizon: int) -> tuple[list[Case], int]:
    """Cases of the episodes, all starting at frame history-1 and sharing one horizon: the
    requested one, capped by the shortest episode. Returns (cases, horizon)."""
    episodes = list(episodes)
    if not episodes:
        raise ValueError("no held-out episodes to evaluate (simulate.test_fraction = 0?)")
    left = room(episodes, history)
    if left < 1:
        raise ValueError(f"held-out episodes have {left + history - 1} steps: too short for {history} history "
                         f"frames (raise simulate.steps_min)")
    h = min(horizon, left)
    return [Case(e, history - 1, h) for e in episodes], h


def case_arrays(cases: list[Case]) -> tuple[np.ndarray, np.ndarray]:
    """Grasp (B, T) and actions (B, T, 3) of the cases, for a model behind uniclothdiff.models.rollouts."""
    return np.stack([c.grasp for c in cases]), np.stack([c.actions for c in cases])
