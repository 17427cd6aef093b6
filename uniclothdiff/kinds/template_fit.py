"""The template-fit perception baseline (TRTM-style, baselines/template_fit.py): a fused point cloud in,
the template-ordered mesh out by graph convolutions over the template's edges, trained on the same
(cloud, mesh) pairs as the DPM, without augmentation."""
from __future__ import annotations

from ..baselines.template_fit import TemplateFitNet, TemplateFitPredictor
from ..data.datasets import PerceptionAugment, PerceptionStats, perception_splits

STATS = PerceptionStats
SIZES = ("hidden", "layers", "groups", "group_size")


def net_config(params) -> dict:
    return {k: getattr(params.template_fit, k) for k in SIZES}


def build_net(cfg: dict, template, stats: PerceptionStats) -> TemplateFitNet:
    return TemplateFitNet(template.vertices, template.edges, *(cfg[k] for k in SIZES))


def make_predictor(net, stats: PerceptionStats, saved: dict, params=None, template=None) -> TemplateFitPredictor:
    return TemplateFitPredictor(net, stats)


def training_data(params, data_dir, template, hand_radius_m: float):
    """Train / validation / test (cloud, mesh) pairs of the fuse output."""
    return perception_splits(data_dir, params.template_fit.val_fraction, PerceptionAugment.none(),
                             train_subset=params.train_subset)
