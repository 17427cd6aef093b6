"""The params sections of the model kinds (registry.py names each kind's section class): the training
budget and keys, the network and objective, and each kind's own settings."""
from __future__ import annotations

from pydantic import Field, model_validator

from ..data.config import AugmentParams
from ..models.config import DiffusionParams, NetParams, RegressionParams, ShapeParams
from ..train.config import TrainParams


class ModelTrainParams(TrainParams):
    """A DPM's or DDM's section: the training keys, the network and both variants' recipes."""

    net: NetParams
    diffusion: DiffusionParams
    regression: RegressionParams


class DPMParams(ModelTrainParams):
    augment: AugmentParams
    shape: ShapeParams
    track_steps: int = Field(..., ge=0, description="sampler steps of an estimate tracked from the one of the "
                             "frame before (perceived histories, closed-loop trials, the service); 0: every "
                             "frame estimated alone")

    @model_validator(mode="after")
    def _track_fits(self):
        # The sampler runs min(sample_steps, steps) steps, the last at t = 0: one tracked step would start
        # there and return the guess, never looking at the new cloud.
        k, runs = self.track_steps, min(self.diffusion.sample_steps, self.diffusion.steps)
        if k and not 2 <= k < runs:
            raise ValueError(f"track_steps = {k} must be 0 or in [2, {runs - 1}] (below the sampler's "
                             f"{runs} steps; 1 would start at t = 0 and keep the previous estimate)")
        return self


class DDMParams(ModelTrainParams):
    history: int = Field(..., ge=1, le=32)
    history_noise_m: float = Field(..., ge=0.0, le=0.1, description="training noise on the history positions")
    perceived_share: float = Field(..., ge=0.0, le=1.0, description="share of every dynamics model's training "
                                   "windows whose history carries the DPM's errors (data/perceived.py)")
    future: int = Field(..., ge=1, le=64)
    commit: int = Field(..., ge=1, le=64, description="steps committed per autoregressive rollout step")

    @model_validator(mode="after")
    def _commit_fits(self):
        if self.commit > self.future:
            raise ValueError(f"commit = {self.commit} must be <= future = {self.future}")
        return self


class GNNParams(TrainParams):
    """AdaptiGraph-style particle GNN dynamics baseline."""

    particles: int = Field(..., ge=4, le=10_000, description="FPS particles of the template")
    radius_m: float = Field(..., gt=0.0, le=2.0, description="edge radius between particles")
    topk: int = Field(..., ge=1, le=64, description="incoming edges per particle (nearest within the radius)")
    hidden: int = Field(..., ge=8, le=4096)
    message_steps: int = Field(..., ge=1, le=32, description="propagation steps per prediction")
    history: int = Field(..., ge=2, le=32, description="frames of history (relative-position features)")


class TemplateFitParams(TrainParams):
    """TRTM-style template-fit perception baseline: a mesh-graph network regressing vertices from a cloud."""

    hidden: int = Field(..., ge=8, le=4096)
    layers: int = Field(..., ge=1, le=64, description="graph convolutions over the template's edges")
    groups: int = Field(..., ge=4, le=4096, description="FPS groups of the point-cloud encoder")
    group_size: int = Field(..., ge=2, le=1024)
