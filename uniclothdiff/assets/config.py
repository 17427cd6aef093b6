"""The `assets` section of params.yaml: the garment templates (assets/garments.py, mesh_import.py) and
their patches."""
from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, model_validator

from ..section import Section


class SquareSpec(Section):
    kind: Literal["square"]
    resolution: int = Field(..., ge=3, le=200, description="vertices per side")
    side_m: float = Field(..., gt=0.02, le=3.0)


class ShirtSpec(Section):
    kind: Literal["tshirt", "longsleeve"]
    resolution: int = Field(..., ge=5, le=100, description="vertices across the body width")
    body_width_m: float = Field(..., gt=0.05, le=2.0)
    body_length_m: float = Field(..., gt=0.05, le=2.0)
    sleeve_length_m: float = Field(..., gt=0.0, le=2.0)
    sleeve_width_m: float = Field(..., gt=0.0, le=2.0)
    neck_width_m: float = Field(..., gt=0.0, le=1.0)
    layer_gap_m: float = Field(..., gt=0.0, le=0.1)

    @model_validator(mode="after")
    def _neck_fits(self):
        if self.neck_width_m >= self.body_width_m:
            raise ValueError(f"neck_width_m = {self.neck_width_m} must be below body_width_m = {self.body_width_m}")
        return self


class MeshSpec(Section):
    kind: Literal["mesh"]
    path: str = Field(..., min_length=1, description="OBJ or PLY file, relative to the project root")
    target_vertices: int | None = Field(..., ge=16, le=100_000,
                                        description="resample to about this many vertices; null keeps the file's")
    scale: float = Field(..., gt=0.0, le=100.0)
    resample: Literal["remesh", "decimate"] = Field(
        ..., description="how target_vertices is reached: ACVD remesh (well-shaped triangles, boundary "
                         "loops kept) or quadric decimation (coarsens only, can leave slivers)")


GarmentSpec = Annotated[Union[SquareSpec, ShirtSpec, MeshSpec], Field(discriminator="kind")]
# The union's tags: pydantic puts one into an error's location, where it is not a key.
GARMENT_KINDS = ("square", "tshirt", "longsleeve", "mesh")


class AssetsParams(Section):
    n_patches: int = Field(..., ge=1, le=4096, description="FPS patch centres per template")
    density_kg_m3: float = Field(..., gt=0.0, le=1e5)
    thickness_m: float = Field(..., gt=0.0, le=0.05)
    specs: dict[str, GarmentSpec]
