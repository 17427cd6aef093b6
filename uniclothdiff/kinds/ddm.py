"""The Diffusion Dynamics Model (and its regression ablation, the paper's "w/o diffusion" Transformer):
history frames, the grasp and the actions in, the future meshes out (models/networks.DynamicsNet,
models/predictors.DynamicsPredictor), trained on windows of the simulate stage's episodes."""
from __future__ import annotations

import numpy as np

from ..data.datasets import DynamicsPrior, DynamicsStats, DynamicsWindows, dynamics_splits
from ..models.config import NetParams
from ..models.networks import DynamicsNet, build_preset_net
from ..models.predictors import DynamicsPredictor, objective_of
from .perceived import evaluated_horizon, rollout_validation  # noqa: F401 (the kind's validation, train/fitting.py)
from .perceived import use_perceived as _use_perceived

STATS = DynamicsStats


def net_config(params) -> dict:
    """Preset, overrides, window lengths and the dynamics prior (everything the network is built from)."""
    mp = params.ddm
    return {"preset": mp.net.preset, "overrides": dict(mp.net.overrides), "n_history": mp.history,
            "n_future": mp.future, "prior": params.dynamics_prior.model_dump()}


def build_net(cfg: dict, template, stats: DynamicsStats) -> DynamicsNet:
    """The network; its velocity and action gains turn inputs into the target's units (the stats')."""
    prior = DynamicsPrior(**cfg["prior"])
    std = np.asarray(stats.disp_std)
    extra = {"n_history": cfg["n_history"], "n_future": cfg["n_future"], "velocity": prior.velocity,
             "vertex_action": prior.vertex_action, "vel_gain": stats.pos_scale / std,
             "act_gain": np.asarray(stats.action_std) / std}
    net = NetParams(preset=cfg["preset"], overrides=cfg["overrides"])
    return build_preset_net(DynamicsNet, "ddm", net, template, extra)


def make_predictor(net, stats: DynamicsStats, saved: dict, params=None, template=None) -> DynamicsPredictor:
    """The network with its variant's objective (as dpm.make_predictor), the grasp's hand radius and the
    prior; for training (params given), the history noise of ddm.history_noise_m (a loaded model predicts)."""
    return DynamicsPredictor(net, objective_of(saved), stats, hand_radius_m=saved["hand_radius_m"],
                             prior=DynamicsPrior(**saved["net"]["prior"]),
                             history_noise_m=params.ddm.history_noise_m if params is not None else 0.0)


def training_data(params, data_dir, template, hand_radius_m: float):
    """Train / validation / test windows of ddm.history frames and ddm.future steps."""
    mp = params.ddm
    return dynamics_splits(data_dir, mp.history, mp.future, mp.val_fraction, hand_radius_m,
                           DynamicsWindows, DynamicsPrior.from_section(params.dynamics_prior),
                           train_subset=params.train_subset)


def use_perceived(params, dpm, observations, train_ds, val_ds):
    """Train on perceived histories of ddm.history frames (kinds/perceived.py); the validation episodes'
    DPM estimates."""
    return _use_perceived(params, params.ddm.history, dpm, observations, train_ds, val_ds)
