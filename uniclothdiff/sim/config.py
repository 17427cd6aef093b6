"""The `simulate` section of params.yaml: the cloth physics, the embodiment, the dynamics episodes and the
perception states of the simulate stage (sim/)."""
from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..section import Section, check_range


class StrategyMix(Section):
    directional: float = Field(..., ge=0.0, le=1.0)
    lift_relocate: float = Field(..., ge=0.0, le=1.0)
    pair_fold: float = Field(..., ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _some_strategy(self):
        if self.directional + self.lift_relocate + self.pair_fold <= 0:
            raise ValueError("at least one strategy weight must be > 0")
        return self


class SimulateParams(Section):
    # Physics (the paper's table where it gives a value).
    dt_s: float = Field(..., gt=1e-4, le=0.05)
    substeps: int = Field(..., ge=1, le=100, description="time steps per recorded action step")
    pd_iterations: int = Field(..., ge=1, le=200, description="fewest local/global iterations per time step")
    pd_max_iterations: int = Field(..., ge=1, le=1000, description="most iterations, until contacts converge")
    pd_tolerance_m: float = Field(..., gt=0.0, le=0.01,
                                  description="contacts converged: no penetration deeper than this")
    stretch_stiffness: float = Field(..., gt=0.0, le=1e7)
    bend_stiffness: float = Field(..., ge=0.0, le=10.0)
    damping: float = Field(..., ge=0.0, lt=1.0)
    gravity_m_s2: float = Field(..., ge=-50.0, le=0.0)
    friction: float = Field(..., ge=0.0, le=5.0, description="Coulomb coefficient, cloth on rigid bodies")
    self_friction: float = Field(..., ge=0.0, le=5.0, description="Coulomb coefficient, cloth on cloth")
    collision_margin_m: float = Field(..., ge=0.0, le=0.05)
    collision_thickness_m: float = Field(..., gt=0.0, le=0.05,
                                         description="distance cloth layers keep (vertex-triangle and edge-edge)")
    max_stretch: float = Field(..., gt=0.0, le=1.0, description="strain limit: largest principal stretch - 1")
    warm_start: bool = Field(..., description="carry contact forces across steps (state beyond positions "
                                                "and velocities, which the models and the analytical "
                                                "baseline cannot see)")
    self_collision: bool
    max_subdivisions: int = Field(..., ge=0, le=6, description="a time step that overstretches or penetrates "
                                                               "is redone as two half steps, this deep at most")
    # Embodiment.
    embodiment: Literal["gripper", "hand"]
    hand_radius_m: float = Field(..., gt=0.0, le=0.2)
    # Dynamics episodes.
    episodes: int = Field(..., ge=1, le=10_000_000)
    steps_min: int = Field(..., ge=1, le=1000)
    steps_max: int = Field(..., ge=1, le=1000)
    action_min_m: float = Field(..., gt=0.0, le=0.5)
    action_max_m: float = Field(..., gt=0.0, le=0.5)
    strategy_mix: StrategyMix
    yaw_range_deg: float = Field(..., ge=0.0, le=180.0,
                                 description="initial cloth yaw drawn in +-this; 180 = any orientation")
    obstacle_probability: float = Field(..., ge=0.0, le=1.0)
    test_fraction: float = Field(..., ge=0.0, lt=1.0, description="share of episodes held out")
    # Perception states.
    perception_states: int = Field(..., ge=0, le=10_000_000)
    drop_height_m: tuple[float, float]
    settle_s: float = Field(..., ge=0.0, le=30.0, description="longest settling of a perception state")
    rest_speed_m_s: float = Field(..., gt=0.0, le=1.0,
                                  description="settling ends once no vertex moves faster than this for 0.1 s")
    # Output and rejection.
    episodes_per_shard: int = Field(..., ge=1, le=100_000)
    max_strain: float = Field(..., gt=0.0, le=10.0, description="reject an episode above this edge strain")
    max_attempts: int = Field(..., ge=1, le=100, description="redraws before an item is given up")
    table_half_size_m: tuple[float, float]

    @model_validator(mode="after")
    def _ranges(self):
        if self.steps_min > self.steps_max:
            raise ValueError(f"steps_min = {self.steps_min} must be <= steps_max = {self.steps_max}")
        if self.action_min_m > self.action_max_m:
            raise ValueError(f"action_min_m = {self.action_min_m} must be <= action_max_m = {self.action_max_m}")
        check_range(self.drop_height_m, 0.001, 2.0, "drop_height_m")
        if min(self.table_half_size_m) <= 0.05:
            raise ValueError(f"table_half_size_m = {list(self.table_half_size_m)} must be > 0.05 m each")
        if self.pd_iterations > self.pd_max_iterations:
            raise ValueError(f"pd_iterations = {self.pd_iterations} must be <= pd_max_iterations = "
                             f"{self.pd_max_iterations}")
        return self
