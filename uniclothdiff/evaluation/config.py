"""The `evaluate` section of params.yaml (the evaluate stage, evaluation/)."""
from __future__ import annotations

from pydantic import Field, model_validator

from ..section import Section


class EvaluateParams(Section):
    horizon: dict[str, int] = Field(..., description="rollout steps per garment (capped by the test episodes)")
    emd_points: int = Field(..., ge=8, le=100_000, description="vertices kept for exact EMD (same indices)")
    max_items: int = Field(..., ge=0, le=1_000_000, description="test items evaluated per table (0: all)")
    samples: int = Field(..., ge=1, le=256, description="samples per prediction of a diffusion model (DPM, DDM): "
                                                      "the first is scored, all give the mean and the spread")
    projection_sweeps: int = Field(..., ge=0, le=10_000, description="most Gauss-Seidel sweeps of the strain "
                                   "projection of each perception method's estimate, a row of its own "
                                   "(evaluation/projection.py; 0: no projected rows)")

    @model_validator(mode="after")
    def _positive_horizons(self):
        for g, h in self.horizon.items():
            if not 1 <= h <= 10_000:
                raise ValueError(f"horizon.{g} = {h} must be in [1, 10000]")
        return self
