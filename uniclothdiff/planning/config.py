"""The `plan` section of params.yaml: the closed-loop MPC trials of the plan stage (planning/)."""
from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..section import Section

TASKS = Literal["lift", "fold_corner", "fold_half", "sleeves_in", "rotate", "pull"]


class PlanParams(Section):
    """Closed-loop MPC trials in the simulator (the plan stage)."""

    tasks: dict[str, list[TASKS]] = Field(..., description="tasks per garment (Table 2)")
    occlusions: list[Literal["self", "external", "combined"]] = Field(..., min_length=1)
    trials: int = Field(..., ge=1, le=10_000, description="seeded trials per task (occlusion types in turn)")
    fold_task: dict[str, TASKS] = Field(..., description="the task of the system-variant, embodiment and "
                                                          "uncertainty runs")
    variant_trials: int = Field(..., ge=0, le=10_000,
                                description="fold trials per system variant (Table 3), hand and uncertainty runs")
    method: Literal["cem", "mppi"]
    iterations: int = Field(..., ge=1, le=1000)
    samples: int = Field(..., ge=2, le=100_000, description="action sequences per iteration")
    horizon: int = Field(..., ge=1, le=64)
    elites: int = Field(..., ge=1, le=100_000)
    init_std_m: float = Field(..., gt=0.0, le=1.0, description="initial per-axis action std (m per step)")
    mppi_lambda: float = Field(..., gt=0.0, le=1e6)
    tau: float = Field(..., gt=0.0, le=1e6, description="grasp softmax temperature (m)")
    regrasp_m: float = Field(..., ge=0.0, le=10.0,
                             description="keep the held vertex until its estimate is this close to its goal")
    top_k: int = Field(..., ge=1, le=100_000, description="vertices of the informed direction")
    cost_mse: float = Field(..., ge=0.0)
    cost_chamfer: float = Field(..., ge=0.0)
    cost_smoothness: float = Field(..., ge=0.0)
    uncertainty_weight: float = Field(..., ge=0.0, description="spread cost of the uncertainty-aware run (0: skip)")
    uncertainty_samples: int = Field(..., ge=2, le=256, description="DDM samples per candidate when spread counts")
    sample_steps: int = Field(..., ge=1, le=10_000, description="DDIM steps of the DDM inside the planner")
    step_budget_factor: float = Field(..., gt=0.0, le=100.0, description="action budget / scripted actions")
    stall_replans: int = Field(..., ge=1, le=1000, description="a trial ends as a stall after this many "
                                                               "consecutive replans that chose the hold")
    success_emd_mm: float = Field(..., gt=0.0, le=10_000.0)
    thresholds_mm: list[float] = Field(..., min_length=1)
    emd_points: int = Field(..., ge=8, le=100_000)

    @model_validator(mode="after")
    def _elites_fit(self):
        if self.elites > self.samples:
            raise ValueError(f"elites = {self.elites} must be <= samples = {self.samples}")
        return self
