"""A fifth model kind, as a contributor would add one: a one-step dynamics Transformer, the DDM's network and
regression objective over windows of one future step, with its own params section (`toy`, of the DDM's
schema). Registered by one line (tests/test_toy_kind.py); nothing else in the package names it."""
from __future__ import annotations

from uniclothdiff.data.datasets import DynamicsPrior, DynamicsStats, DynamicsWindows, dynamics_splits
from uniclothdiff.kinds import ddm

STATS = DynamicsStats
build_net = ddm.build_net


def net_config(params) -> dict:
    mp = params.toy
    return {"preset": mp.net.preset, "overrides": dict(mp.net.overrides), "n_history": mp.history,
            "n_future": mp.future, "prior": params.dynamics_prior.model_dump()}


def make_predictor(net, stats, saved: dict, params=None, template=None):
    return ddm.make_predictor(net, stats, saved, None)  # no training noise


def training_data(params, data_dir, template, hand_radius_m: float):
    mp = params.toy
    return dynamics_splits(data_dir, mp.history, mp.future, mp.val_fraction, hand_radius_m, DynamicsWindows,
                           DynamicsPrior.from_section(params.dynamics_prior), val_future=params.ddm.future,
                           train_subset=params.train_subset)
