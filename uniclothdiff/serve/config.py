"""The `deploy` section of params.yaml: the bundle of the deploy stage and the planning service (serve/)."""
from __future__ import annotations

from pydantic import Field, model_validator

from ..section import Section, check_box, check_range


class DeployParams(Section):
    """The deploy stage's bundle and the planning service (`uniclothdiff serve`): request limits,
    the robot's workspace and table height in its base frame, planner budget caps, alignment."""

    max_points: int = Field(..., ge=16, le=10_000_000, description="points per cloud in a request")
    min_points: int = Field(..., ge=1, le=1_000_000,
                            description="fewest points (rows) of a cloud in a request; fewer get 422")
    max_body_bytes: int = Field(..., ge=1024, le=2**31 - 1, description="request body limit (bytes)")
    max_pending: int = Field(..., ge=1, le=10_000, description="requests waiting for the engine; more get 429")
    max_history: int = Field(..., ge=0, le=64, description="previous observations a plan request may carry")
    workspace_min_m: tuple[float, float, float]
    workspace_max_m: tuple[float, float, float]
    floor_m: float = Field(..., ge=-10.0, le=10.0,
                           description="table surface height in the robot base frame (the grasp path stays above)")
    max_iterations: int = Field(..., ge=1, le=1000, description="cap of a request's planner iterations")
    max_samples: int = Field(..., ge=2, le=100_000, description="cap of a request's action samples per iteration")
    max_horizon: int = Field(..., ge=1, le=64, description="cap of a request's planning horizon")
    uncertainty_samples: int = Field(..., ge=2, le=256, description="DDM / DPM samples of a request's spread")
    scale_range: tuple[float, float]
    icp_max_distance_m: float = Field(..., gt=0.0, le=1.0, description="ICP correspondence distance")
    icp_iterations: int = Field(..., ge=1, le=1000)
    icp_max_rotation_deg: float = Field(..., ge=0.0, le=180.0, description="larger ICP rotations are refused")

    @model_validator(mode="after")
    def _ranges(self):
        check_box(self.workspace_min_m, self.workspace_max_m, "workspace_min_m", "workspace_max_m")
        if not self.workspace_min_m[2] <= self.floor_m <= self.workspace_max_m[2]:
            raise ValueError(f"floor_m = {self.floor_m} must lie within the workspace heights "
                             f"[{self.workspace_min_m[2]}, {self.workspace_max_m[2]}]")
        if self.min_points > self.max_points:
            raise ValueError(f"min_points = {self.min_points} must be <= max_points = {self.max_points}")
        check_range(self.scale_range, 0.1, 10.0, "scale_range")
        if not self.scale_range[0] <= 1.0 <= self.scale_range[1]:
            raise ValueError(f"scale_range = {list(self.scale_range)} must contain 1.0")
        return self
