"""The particle-GNN dynamics baseline (AdaptiGraph-style, baselines/gnn.py): the DDM's inputs in, one step
at a time on farthest-point particles. It trains on the DDM's windows (ddm.future steps, reached by
rolling itself out one step at a time, errors carried forward), so that every dynamics model is supervised
on the same future frames of the same histories: one training protocol (docs/decisions.md#one-protocol)."""
from __future__ import annotations

import numpy as np

from ..baselines.gnn import GNNPredictor, GNNWindows, ParticleGNN
from ..data.datasets import DynamicsPrior, DynamicsStats, dynamics_splits
from .perceived import evaluated_horizon, rollout_validation  # noqa: F401 (the kind's validation, train/fitting.py)
from .perceived import use_perceived as _use_perceived

STATS = DynamicsStats
SIZES = ("particles", "radius_m", "topk", "hidden", "message_steps", "history")


def net_config(params) -> dict:
    """The network's sizes and prior; rollout_steps (the training windows' length, ddm.future) for the record."""
    return {**{k: getattr(params.gnn, k) for k in SIZES}, "rollout_steps": params.ddm.future,
            "prior": params.dynamics_prior.model_dump()}


def build_net(cfg: dict, template, stats: DynamicsStats) -> ParticleGNN:
    """The network; its length scales are in the stats' position units."""
    s = stats.pos_scale
    return ParticleGNN(template.vertices, cfg["particles"], cfg["radius_m"] / s, cfg["topk"], cfg["hidden"],
                       cfg["message_steps"], cfg["history"], vel_scale=np.asarray(stats.disp_std) / s,
                       prior=DynamicsPrior(**cfg["prior"]))


def make_predictor(net, stats: DynamicsStats, saved: dict, params=None, template=None) -> GNNPredictor:
    return GNNPredictor(net, stats, saved["hand_radius_m"], DynamicsPrior(**saved["net"]["prior"]))


def training_data(params, data_dir, template, hand_radius_m: float):
    """Training, validation and test windows of the DDM's ddm.future steps: every dynamics model trains and
    validates on the same windows."""
    mp = params.gnn
    return dynamics_splits(data_dir, mp.history, params.ddm.future, mp.val_fraction, hand_radius_m, GNNWindows,
                           DynamicsPrior.from_section(params.dynamics_prior), train_subset=params.train_subset)


def use_perceived(params, dpm, observations, train_ds, val_ds):
    """Train on perceived histories of gnn.history frames (kinds/perceived.py); the validation episodes'
    DPM estimates."""
    return _use_perceived(params, params.gnn.history, dpm, observations, train_ds, val_ds)
