"""Typed schema of the model sections of params.yaml: the networks and diffusion recipes, the shared
`training:` block, the DPM, DDM, GNN and template fit, and the dynamics prior every dynamics model is told.

`config.py` assembles them with the data-generation, evaluation, planning and deploy sections into the
whole file's schema (`config.Params`); import from there.
"""
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class Section(BaseModel):
    """A params section: unknown keys are refused, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class NetParams(Section):
    preset: Literal["tiny", "cpu", "small", "paper"]
    overrides: dict[str, int | float | list[int]] = Field(..., description="sizes replacing the preset's")


class DiffusionParams(Section):
    steps: int = Field(..., ge=2, le=10_000, description="diffusion steps T of training and DDPM sampling")
    schedule: Literal["linear", "scaled_linear", "cosine"]
    prediction: Literal["eps", "x0", "v"] = Field(..., description="what the network predicts")
    weighting: Literal["uniform", "min_snr"] = Field(..., description="loss weighting over timesteps "
                                                                       "(min_snr: gamma 5)")
    sample_steps: int = Field(..., ge=1, le=10_000, description="DDIM steps at inference")
    eta: float = Field(..., ge=0.0, le=1.0, description="DDIM stochasticity (1 = ancestral on the sub-sequence)")


class RegressionParams(Section):
    """The regression ablation's own settings (its training reads these, never `diffusion`)."""

    loss: Literal["mse", "l1"] = Field(..., description="loss on the predicted targets (the paper: mse)")


class TrainingParams(Section):
    """The training keys every model shares (params.yaml's `training:` block, merged into each model's
    section with `<<: *train`); a model's section may override any of them."""

    grad_accum: int = Field(..., ge=1, le=4096)
    lr: float = Field(..., gt=0.0, le=1.0)
    weight_decay: float = Field(..., ge=0.0, le=1.0)
    warmup_steps: int = Field(..., ge=0, le=10_000_000)
    min_lr_ratio: float = Field(..., ge=0.0, le=1.0)
    clip_norm: float = Field(..., gt=0.0, le=1e6)
    ema_decay: float = Field(..., ge=0.0, lt=1.0)
    precision: Literal["auto", "fp32", "bf16"]
    checkpoint_every: int = Field(..., ge=1, le=10_000_000)
    log_every: int = Field(..., ge=1, le=10_000_000)
    val_fraction: float = Field(..., ge=0.0, lt=1.0, description="share of training episodes for validation")


class _TrainParams(TrainingParams):
    """What the shared training loop needs, for every model of the project: the shared keys plus the
    model's own budget."""

    steps: int = Field(..., ge=1, le=10_000_000, description="optimizer steps")
    batch_size: int = Field(..., ge=1, le=1_000_000, description="global batch per optimizer step")

    @model_validator(mode="after")
    def _batch_divides(self):
        if self.batch_size % self.grad_accum:
            raise ValueError(f"batch_size = {self.batch_size} must be a multiple of grad_accum = {self.grad_accum}")
        return self


class _ModelTrainParams(_TrainParams):
    net: NetParams
    diffusion: DiffusionParams
    regression: RegressionParams


class AugmentParams(Section):
    """The DPM's training-time augmentation (data.datasets.PerceptionAugment; the training split only)."""

    rotate_z: bool = Field(..., description="turn cloud and mesh about z, within the range the template's "
                                         "symmetry and simulate.yaw_range_deg allow")
    jitter_m: float = Field(..., ge=0.0, le=0.05, description="Gaussian noise on the points")
    resample: bool = Field(..., description="draw the points with replacement from the stored cloud")


class DPMParams(_ModelTrainParams):
    augment: AugmentParams


class DDMParams(_ModelTrainParams):
    history: int = Field(..., ge=1, le=32)
    history_noise_m: float = Field(..., ge=0.0, le=0.1, description="training noise on the history positions")
    future: int = Field(..., ge=1, le=64)
    commit: int = Field(..., ge=1, le=64, description="steps committed per autoregressive rollout step")

    @model_validator(mode="after")
    def _commit_fits(self):
        if self.commit > self.future:
            raise ValueError(f"commit = {self.commit} must be <= future = {self.future}")
        return self


class DynamicsPriorParams(Section):
    """What every dynamics model (DDM, regression Transformer, GNN) is told (data.datasets.DynamicsPrior)."""

    velocity: bool = Field(..., description="each vertex's last per-step displacement")
    vertex_action: bool = Field(..., description="the action on the grasped vertices of each future frame")
    height: bool = Field(..., description="absolute height above the table (positions centred in x-y only)")
    pin_grasp: bool = Field(..., description="grasped vertices follow the action exactly")
    residual_velocity: bool = Field(..., description="predict the change from the last per-step displacement")


class GNNParams(_TrainParams):
    """AdaptiGraph-style particle GNN dynamics baseline."""

    particles: int = Field(..., ge=4, le=10_000, description="FPS particles of the template")
    radius_m: float = Field(..., gt=0.0, le=2.0, description="edge radius between particles")
    topk: int = Field(..., ge=1, le=64, description="incoming edges per particle (nearest within the radius)")
    hidden: int = Field(..., ge=8, le=4096)
    message_steps: int = Field(..., ge=1, le=32, description="propagation steps per prediction")
    history: int = Field(..., ge=2, le=32, description="frames of history (relative-position features)")
    rollout_steps: int = Field(..., ge=1, le=64, description="steps of the multi-step training rollout")


class TemplateFitParams(_TrainParams):
    """TRTM-style template-fit perception baseline: a mesh-graph network regressing vertices from a cloud."""

    hidden: int = Field(..., ge=8, le=4096)
    layers: int = Field(..., ge=1, le=64, description="graph convolutions over the template's edges")
    groups: int = Field(..., ge=4, le=4096, description="FPS groups of the point-cloud encoder")
    group_size: int = Field(..., ge=2, le=1024)
