"""Saved models: a network rebuilt from its saved sizes, wrapped with its objective and world-frame
inference, written (save_model) and read back (load_predictor) as safetensors + JSON.

The train stages (fitting.py) write models with these functions; evaluate, plan and the deploy bundle
read them back. It imports no training, simulation or study-only code, so the serving path loads models
with the base install (the baselines' modules are imported only for a GNN or template-fit model).
"""
from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import torch

from ..checkpoint import load_stats, load_weights, save_weights
from ..config import ConfigError
from ..data.datasets import DynamicsPrior, DynamicsStats, PerceptionStats
from ..registry import KINDS
from .networks import PRESETS, DynamicsNet, PerceptionNet
from .predictors import Diffusion, DynamicsPredictor, PerceptionPredictor

NETS = {"dpm": PerceptionNet, "ddm": DynamicsNet}
# The initial weights of a model that is loaded next: any fixed seed (they are overwritten), so that loading
# leaves the global torch RNG as it always did.
LOAD_INIT_SEED = 0
# History noise is a training input (ddm.history_noise_m); a loaded model only predicts.
LOADED_HISTORY_NOISE_M = 0.0


def build_net(kind: str, net_params, template, extra: dict | None = None):
    """The network of a model kind at the preset's sizes with the params' overrides (initialised from torch's
    global RNG: make_net seeds it)."""
    cls = NETS[kind]
    allowed = sorted(set(inspect.signature(cls.__init__).parameters) & set(PRESETS[net_params.preset]))
    for key in net_params.overrides:
        if key not in allowed:
            raise ConfigError(f"params.yaml: {kind}.net.overrides.{key}: unknown size (allowed: {', '.join(allowed)})")
    sizes = {**net_params.overrides, **(extra or {})}
    return cls.from_preset(net_params.preset, template.vertices, template.patch_of_vertex, template.patch_centres,
                           **sizes)


def make_net(kind: str, cfg: dict, template, stats, init_seed: int):
    """The network of a model kind from its saved sizes (the GNN's length scales come from the stats), its
    initial weights drawn from init_seed (seeds.init for a model to train)."""
    from ..config import NetParams

    torch.manual_seed(init_seed)
    if kind == "dpm":
        return build_net(kind, NetParams(preset=cfg["preset"], overrides=cfg["overrides"]), template)
    prior = model_prior(cfg)
    if kind == "ddm":
        std = np.asarray(stats.disp_std)
        extra = {"n_history": cfg["n_history"], "n_future": cfg["n_future"], "velocity": prior.velocity,
                 "vertex_action": prior.vertex_action, "vel_gain": stats.pos_scale / std,
                 "act_gain": np.asarray(stats.action_std) / std}
        return build_net(kind, NetParams(preset=cfg["preset"], overrides=cfg["overrides"]), template, extra)
    if kind == "gnn":
        from ..baselines.gnn import ParticleGNN

        s = stats.pos_scale
        return ParticleGNN(template.vertices, cfg["particles"], cfg["radius_m"] / s, cfg["topk"], cfg["hidden"],
                           cfg["message_steps"], cfg["history"], vel_scale=np.asarray(stats.disp_std) / s,
                           prior=prior)
    from ..baselines.template_fit import TemplateFitNet

    return TemplateFitNet(template.vertices, template.edges, cfg["hidden"], cfg["layers"], cfg["groups"],
                          cfg["group_size"])


def model_prior(cfg: dict) -> DynamicsPrior:
    """The dynamics prior of a DDM's or GNN's saved sizes (perception models have none)."""
    return DynamicsPrior(**cfg["prior"]) if "prior" in cfg else DynamicsPrior()


def make_predictor(kind: str, net, variant: str, stats, *, diffusion, regression, hand_radius_m: float,
                   prior: DynamicsPrior, history_noise_m: float):
    """A network wrapped with its objective and world-frame inference. A DPM or DDM reads the diffusion
    settings (a DiffusionParams) for the diffusion variant and the regression settings (a RegressionParams)
    for the other one; each is a params section or a saved model's copy of it, so nothing here has a default."""
    recipe = Diffusion(**diffusion.model_dump()) if variant == "diffusion" else None
    loss = regression.loss if variant == "regression" and regression is not None else None
    if kind == "dpm":
        return PerceptionPredictor(net, variant, stats, diffusion=recipe, regression_loss=loss)
    if kind == "ddm":
        return DynamicsPredictor(net, variant, stats, diffusion=recipe, regression_loss=loss,
                                 hand_radius_m=hand_radius_m, prior=prior, history_noise_m=history_noise_m)
    if kind == "gnn":
        from ..baselines.gnn import GNNPredictor

        return GNNPredictor(net, stats, hand_radius_m, prior)
    from ..baselines.template_fit import TemplateFitPredictor

    return TemplateFitPredictor(net, stats)


def save_model(model_dir: Path, net, kind: str, garment: str, variant: str, cfg: dict, stats, template,
               diffusion=None, hand_radius_m: float = 0.0, regression=None) -> None:
    """Weights, normalisation statistics and everything load_predictor needs to rebuild the model."""
    config = {"kind": kind, "garment": garment, "variant": variant, "net": cfg,
              "diffusion": diffusion.model_dump() if diffusion else None,
              **({"regression": regression.model_dump()} if regression else {}),
              "hand_radius_m": hand_radius_m, "n_vertices": template.n_vertices}
    Path(model_dir).mkdir(parents=True, exist_ok=True)
    save_weights(net, Path(model_dir) / "model", config, stats.as_tensors())


def load_predictor(model_dir: Path, template):
    """A trained model (EMA weights) from a train stage output, ready to predict; its config as .config."""
    from ..config import DiffusionParams, RegressionParams

    cfg = load_weights(None, Path(model_dir) / "model", config_only=True)[0]
    kind = cfg["kind"]
    if kind not in KINDS:
        raise ValueError(f"{model_dir}: model kind {kind!r} is not one of {tuple(KINDS)}")
    if cfg["n_vertices"] != template.n_vertices:
        raise ValueError(f"{model_dir}: trained for {cfg['n_vertices']} vertices, the template has "
                         f"{template.n_vertices}")
    stats_cls = PerceptionStats if KINDS[kind].perception else DynamicsStats
    # The GNN's length scales depend on the stats: read them before building the network.
    tensors = load_stats(Path(model_dir) / "model")
    stats = stats_cls.from_tensors(tensors)
    net = make_net(kind, cfg["net"], template, stats, LOAD_INIT_SEED)
    load_weights(net, Path(model_dir) / "model")
    d = DiffusionParams(**cfg["diffusion"]) if cfg["diffusion"] else None
    r = RegressionParams(**cfg["regression"]) if cfg.get("regression") else None
    predictor = make_predictor(kind, net.eval(), cfg["variant"], stats, diffusion=d, regression=r,
                               hand_radius_m=cfg["hand_radius_m"], prior=model_prior(cfg["net"]),
                               history_noise_m=LOADED_HISTORY_NOISE_M)
    predictor.config = cfg
    return predictor
