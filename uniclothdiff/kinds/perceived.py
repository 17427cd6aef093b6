"""What the dynamics kinds (ddm, gnn) take from perception: the DPM's estimates of the episodes' first frames.

The fuse stage observes the first fuse.dynamics_first_frames frames of every episode. The DPM (the
garment's diffusion model, which never trains on these frames) estimates them as a robot would, each
tracked from the one before at dpm.track_steps; the estimates of the training episodes minus the truth are the pool of error histories that
perceived-input training draws from (data/perceived.py), and those of the validation episodes are the
perceived half of the validation: the evaluate stage's protocol (every episode rolled out from frame H-1
over the test's horizon, from the true and from the perceived history) on the validation split.
"""
from __future__ import annotations

import numpy as np

from ..data.cases import case_arrays, make_cases, room
from ..data.perceived import PerceivedErrors
from ..models.predictors import sequence_estimates
from ..models.rollouts import LearnedDynamics, no_motion


def episode_estimates(dpm, observations, episodes, frames: int, seed: int, track_steps: int) -> np.ndarray:
    """DPM estimates (E, frames, V, 3) of the first `frames` frames of each episode, from the fused episode
    observations: each frame alone (track_steps 0) or tracked from the episode's estimate of the frame
    before (dpm.track_steps; models/predictors.sequence_estimates)."""
    episodes = list(episodes)
    by_key = {(o.index, o.frame): o for o in observations if o.source == "episode"}
    missing = [(e.index, f) for e in episodes for f in range(frames) if (e.index, f) not in by_key]
    if missing:
        raise ValueError(f"fuse output lacks episode {missing[0][0]} frame {missing[0][1]}: perceived histories "
                         f"need fuse.dynamics_first_frames >= {frames}")
    clouds = np.stack([[by_key[(e.index, f)].points for f in range(frames)] for e in episodes])
    return sequence_estimates(dpm, clouds, seed, track_steps)


def error_histories(estimated: np.ndarray, episodes) -> np.ndarray:
    """(E, frames, V, 3) float32: each episode's estimates minus its true first frames (m)."""
    truth = np.stack([e.positions[:estimated.shape[1]] for e in episodes])
    return (estimated - truth).astype(np.float32)


def use_perceived(params, history: int, dpm, observations, train_ds, val_ds) -> np.ndarray | None:
    """The DPM's estimates of the training and validation episodes' first `history` frames: the training
    windows draw from the training episodes' errors for a share ddm.perceived_share of their histories
    (data/perceived.py); returns the validation episodes' estimates (None without validation episodes)."""
    episodes = list(train_ds.episodes) + (list(val_ds.episodes) if val_ds else [])
    est = episode_estimates(dpm, observations, episodes, history, params.seed, params.dpm.track_steps)
    n = len(train_ds.episodes)
    train_ds.use_perceived(PerceivedErrors(error_histories(est[:n], train_ds.episodes), params.ddm.perceived_share,
                                           params.dynamics_prior.height))
    return est[n:] if val_ds else None


def rollout_validation(predictor, episodes, estimated: np.ndarray | None, horizon: int, commit: int | None,
                       seed: int) -> dict:
    """The evaluate stage's dynamics protocol (data/cases.make_cases) on validation episodes: each rolled out
    from frame H-1 (H the model's history) over `horizon` actions (the train stages pass the test's own,
    evaluated_horizon), capped by the shortest episode's room, from the true first frames and, given the DPM's
    estimates (E, >= H, V, 3), from the perceived ones. Mean over episodes of the mean over steps of the
    per-vertex squared distance (m^2), as the evaluate stage's mse_mm2 rows (one sample of a diffusion
    model), with no motion on the same histories as the reference; mse_m2 is the mean over the histories
    (the score a train stage keeps its best checkpoint by). commit: steps kept per window (None: the model's
    whole window; the train stages use that, so that ddm.commit stays an inference knob; its default
    commits the whole window, the same protocol). {} when the episodes are too short for the history."""
    episodes = list(episodes)
    if not episodes or room(episodes, predictor.history) < 1:
        return {}
    cases, steps = make_cases(episodes, predictor.history, horizon)
    grasp, actions = case_arrays(cases)
    truth = np.stack([c.truth for c in cases])
    histories = {"gt": np.stack([c.episode.positions[:c.start + 1] for c in cases])}
    if estimated is not None:
        histories["perceived"] = estimated[:, :predictor.history]
    out = {"horizon": int(steps), "episodes": len(cases)}
    for name, hist in histories.items():
        model = LearnedDynamics(predictor, samples=1, commit=commit, seed=seed)
        for label, pred in ((name, model(hist, grasp, actions)[0]), (f"{name}_no_motion",
                                                                    no_motion(hist, grasp, actions)[0])):
            per_step = np.mean(np.sum((pred - truth) ** 2, axis=-1), axis=-1)  # (E, T)
            out[f"{label}_mse_m2"] = float(per_step.mean(axis=1).mean())
    out["mse_m2"] = float(np.mean([out[f"{name}_mse_m2"] for name in histories]))
    return out


def evaluated_horizon(test_episodes, history: int, horizon: int) -> int:
    """The horizon the evaluate stage rolls the test episodes out over (evaluate.horizon capped by the
    shortest test episode; with evaluate.max_items 0, every test episode): the validation's, so that
    validation and test score the same number of steps. Only the episodes' lengths are read."""
    episodes = list(test_episodes)
    if not episodes or room(episodes, history) < 1:
        return horizon
    return make_cases(episodes, history, horizon)[1]
