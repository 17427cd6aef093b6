"""The parts of a DPM's or DDM's params section that describe the network and its objective: the preset
sizes (models/networks.py), the diffusion recipe (models/diffusion.py) and the regression ablation's loss."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..section import Section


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


class ShapeParams(Section):
    """The shape term of the DPM's objective (models/shape.py), for both variants alike."""

    edge_weight: float = Field(..., ge=0.0, le=100.0, description="weight of the mean squared edge strain "
                                                                     "(length / rest length - 1) of the estimate")
