"""The training keys of params.yaml: the `training:` block every model shares and the budget each model's
section adds (the training loop, train/loop.py, runs on these)."""
from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..section import Section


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


class TrainParams(TrainingParams):
    """What the shared training loop needs, for every model of the project: the shared keys plus the
    model's own budget."""

    steps: int = Field(..., ge=1, le=10_000_000, description="optimizer steps")
    batch_size: int = Field(..., ge=1, le=1_000_000, description="global batch per optimizer step")

    @model_validator(mode="after")
    def _batch_divides(self):
        if self.batch_size % self.grad_accum:
            raise ValueError(f"batch_size = {self.batch_size} must be a multiple of grad_accum = {self.grad_accum}")
        return self
