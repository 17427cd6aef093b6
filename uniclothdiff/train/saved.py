"""Saved models: a network rebuilt from its saved sizes, wrapped with its objective and world-frame
inference, written (save_model) and read back (load_predictor) as safetensors + JSON.

Every kind-specific step goes through the kind's module (registry.kind_module): its sizes, network and
predictor. The train stages (fitting.py) write models with these functions; evaluate, plan and the
deploy bundle read them back. It imports no training, simulation or study-only code, so the serving path
loads models with the base install (a kind's module is imported only for a model of that kind).
"""
from __future__ import annotations

from pathlib import Path

import torch

from ..registry import KINDS, kind_module
from .checkpoint import load_stats, load_weights, save_weights

# The initial weights of a model that is loaded next: any fixed seed (they are overwritten), so that loading
# leaves the global torch RNG as it always did.
LOAD_INIT_SEED = 0


def make_net(kind: str, cfg: dict, template, stats, init_seed: int):
    """The network of a model kind from its saved sizes (some kinds' length scales come from the stats),
    its initial weights drawn from init_seed (seeds.init for a model to train)."""
    torch.manual_seed(init_seed)
    return kind_module(kind).build_net(cfg, template, stats)


def model_config(params, kind: str, garment: str, variant: str, template, hand_radius_m: float) -> dict:
    """The JSON saved beside a model's weights: everything load_predictor rebuilds it from, and nothing that
    could fall back to a default. A variant keeps its own recipe only, the section's key of its name (dpm.diffusion
    or dpm.regression, as dvc.yaml's dpm.${variant}); "diffusion" is null for every other (a baseline has none)."""
    recipe = getattr(getattr(params, kind), variant, None)
    recipes = {"diffusion": None, **({variant: recipe.model_dump()} if recipe is not None else {})}
    return {"kind": kind, "garment": garment, "variant": variant, "net": kind_module(kind).net_config(params),
            **recipes, "hand_radius_m": hand_radius_m, "n_vertices": template.n_vertices}


def make_predictor(net, stats, config: dict, params=None, template=None):
    """A network wrapped by its kind with its objective and world-frame inference, from a saved model's
    config (model_config); params and the template when it is to be trained (training-only options)."""
    return kind_module(config["kind"]).make_predictor(net, stats, config, params, template)


def save_model(model_dir: Path, net, config: dict, stats) -> None:
    """Weights, normalisation statistics and the model's config (model_config)."""
    Path(model_dir).mkdir(parents=True, exist_ok=True)
    save_weights(net, Path(model_dir) / "model", config, stats.as_tensors())


def load_predictor(model_dir: Path, template):
    """A trained model (EMA weights) from a train stage output, ready to predict; its config as .config."""
    cfg = load_weights(None, Path(model_dir) / "model", config_only=True)[0]
    kind = cfg["kind"]
    if kind not in KINDS:
        raise ValueError(f"{model_dir}: model kind {kind!r} is not one of {tuple(KINDS)}")
    if cfg["n_vertices"] != template.n_vertices:
        raise ValueError(f"{model_dir}: trained for {cfg['n_vertices']} vertices, the template has "
                         f"{template.n_vertices}")
    module = kind_module(kind)
    # Some kinds' length scales depend on the stats: read them before building the network.
    stats = module.STATS.from_tensors(load_stats(Path(model_dir) / "model"))
    net = make_net(kind, cfg["net"], template, stats, LOAD_INIT_SEED)
    load_weights(net, Path(model_dir) / "model")
    predictor = module.make_predictor(net.eval(), stats, cfg)
    predictor.config = cfg
    return predictor
