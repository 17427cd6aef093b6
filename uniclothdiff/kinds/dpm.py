"""The Diffusion Perception Model (and its regression ablation, the paper's "w/o diffusion"
Transformer): a fused point cloud in, the template-ordered mesh out (models/networks.PerceptionNet,
models/predictors.PerceptionPredictor), trained on the fuse stage's (cloud, mesh) pairs."""
from __future__ import annotations

from ..data.datasets import PerceptionAugment, PerceptionStats, augment_rotation_deg, perception_splits
from ..models.config import NetParams
from ..models.networks import PerceptionNet, build_preset_net
from ..models.predictors import PerceptionPredictor, objective_of
from ..models.shape import EdgeLengthLoss

STATS = PerceptionStats


def net_config(params) -> dict:
    """The network's preset and size overrides (params dpm.net)."""
    return {"preset": params.dpm.net.preset, "overrides": dict(params.dpm.net.overrides)}


def build_net(cfg: dict, template, stats: PerceptionStats) -> PerceptionNet:
    return build_preset_net(PerceptionNet, "dpm", NetParams(preset=cfg["preset"], overrides=cfg["overrides"]), template)


def make_predictor(net, stats: PerceptionStats, saved: dict, params=None, template=None) -> PerceptionPredictor:
    """The network with its variant's objective: the diffusion recipe, or the regression loss. params and
    the template: given when training, for the shape term (dpm.shape) of both variants."""
    weight = params.dpm.shape.edge_weight if params is not None else 0.0
    shape = EdgeLengthLoss.of_template(template, stats.pos_scale, weight) if weight > 0 else None
    return PerceptionPredictor(net, objective_of(saved), stats, shape)


def augment(params, template) -> PerceptionAugment:
    """The DPM's training augmentation from params (the rotation range from the template's symmetry)."""
    a = params.dpm.augment
    rotate = augment_rotation_deg(template.vertices, params.simulate.yaw_range_deg) if a.rotate_z else 0.0
    return PerceptionAugment(rotate, a.jitter_m, a.resample)


def training_data(params, data_dir, template, hand_radius_m: float):
    """Train / validation / test (cloud, mesh) pairs of the fuse output; the training split augments."""
    return perception_splits(data_dir, params.dpm.val_fraction, augment(params, template),
                             train_subset=params.train_subset)
