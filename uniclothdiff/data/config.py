"""The data settings of the models' sections: the DPM's training augmentation and the dynamics prior every
dynamics model is told (data/datasets.py: PerceptionAugment, DynamicsPrior)."""
from __future__ import annotations

from pydantic import Field

from ..section import Section


class AugmentParams(Section):
    """The DPM's training-time augmentation (data.datasets.PerceptionAugment; the training split only)."""

    rotate_z: bool = Field(..., description="turn cloud and mesh about z, within the range the template's "
                                         "symmetry and simulate.yaw_range_deg allow")
    jitter_m: float = Field(..., ge=0.0, le=0.05, description="Gaussian noise on the points")
    resample: bool = Field(..., description="draw the points with replacement from the stored cloud")


class DynamicsPriorParams(Section):
    """What every dynamics model (DDM, regression Transformer, GNN) is told (data.datasets.DynamicsPrior)."""

    velocity: bool = Field(..., description="each vertex's last per-step displacement")
    vertex_action: bool = Field(..., description="the action on the grasped vertices of each future frame")
    height: bool = Field(..., description="absolute height above the table (positions centred in x-y only)")
    pin_grasp: bool = Field(..., description="grasped vertices follow the action exactly")
    residual_velocity: bool = Field(..., description="predict the change from the last per-step displacement")
