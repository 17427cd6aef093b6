"""The `fuse` section of params.yaml: cameras, sensor model, fusion and augmentation of the fuse stage
(perception/)."""
from __future__ import annotations

from typing import Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from ..section import Section, check_box, check_range


class OcclusionMix(Section):
    self_: float = Field(..., ge=0.0, le=1.0, alias="self")
    external: float = Field(..., ge=0.0, le=1.0)
    combined: float = Field(..., ge=0.0, le=1.0)

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    @model_validator(mode="after")
    def _some_type(self):
        if self.self_ + self.external + self.combined <= 0:
            raise ValueError("at least one occlusion weight must be > 0")
        return self

    def weights(self) -> dict[str, float]:
        return {"self": self.self_, "external": self.external, "combined": self.combined}


class FuseParams(Section):
    # Cameras.
    camera: Literal["d435", "l515"]
    image_scale: float = Field(..., gt=0.05, le=1.0, description="shrinks resolution and focal length (speed)")
    cameras: int = Field(..., ge=1, le=8, description="views fused per observation (1 = one-camera robot)")
    distance_m: tuple[float, float]
    elevation_deg: tuple[float, float]
    azimuth_deg: tuple[float, float]
    # Sensor realism.
    noise_base_m: float = Field(..., ge=0.0, le=0.05)
    noise_quad_per_m: float = Field(..., ge=0.0, le=0.1, description="sigma(z) = base + quad * z^2")
    edge_threshold_m: float = Field(..., gt=0.0, le=1.0)
    edge_dropout: float = Field(..., ge=0.0, le=1.0)
    grazing_deg: float = Field(..., gt=0.0, le=90.0)
    quantisation_m: float = Field(..., ge=0.0, le=0.01)
    # Fusion and augmentation.
    calibration_rotation_deg: float = Field(..., ge=0.0, le=10.0)
    calibration_translation_m: float = Field(..., ge=0.0, le=0.05)
    dropout: tuple[float, float]
    jitter_m: float = Field(..., ge=0.0, le=0.02)
    voxel_m: float = Field(..., ge=0.0, le=0.05)
    points: int = Field(..., ge=16, le=200_000)
    occlusion: OcclusionMix
    dynamics_first_frames: int = Field(..., ge=0, le=100, description="frames fused at the start of each episode (perceived histories)")
    manipulation_frames: int | dict[str, int] = Field(..., description="frames fused inside each training "
                                                      "episode, after its first frames: states in mid-manipulation "
                                                      "the DPM trains on (one count, or one per garment)")

    @field_validator("manipulation_frames", mode="before")
    @classmethod
    def _counts(cls, value):
        # Checked here, before pydantic's int | dict union, whose errors name its branches, not the garment.
        items = value.items() if isinstance(value, dict) else [(None, value)]
        for key, n in items:
            name = "manipulation_frames" + ("" if key is None else f".{key}")
            if not isinstance(key, (str, type(None))) or isinstance(n, bool) or not isinstance(n, int) \
                    or not 0 <= n <= 100:
                raise ValueError(f"{name} = {n!r} must be an integer in [0, 100] (one count, or one per garment)")
        return value
    observations_per_shard: int = Field(..., ge=1, le=100_000)
    workspace_min_m: tuple[float, float, float]
    workspace_max_m: tuple[float, float, float]

    @model_validator(mode="after")
    def _ranges(self):
        check_range(self.distance_m, 0.05, 5.0, "distance_m")
        check_range(self.elevation_deg, 0.0, 90.0, "elevation_deg")
        check_range(self.azimuth_deg, -360.0, 720.0, "azimuth_deg")
        check_range(self.dropout, 0.0, 0.9, "dropout")
        check_box(self.workspace_min_m, self.workspace_max_m, "workspace_min_m", "workspace_max_m")
        return self

    def manipulation_frames_of(self, garment: str) -> int:
        """The garment's count of mid-manipulation frames (the one count, or its entry)."""
        counts = self.manipulation_frames
        if not isinstance(counts, dict):
            return counts
        if garment not in counts:
            raise ValueError(f"fuse.manipulation_frames has no entry for garment {garment!r} (has: {sorted(counts)})")
        return counts[garment]
