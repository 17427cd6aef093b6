"""Typed schema of params.yaml: one section per stage plus seed, garments and compute.

Every stage validates the whole file before doing anything. A bad key, type or range
raises ConfigError with one line naming the key, the value and what is allowed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Union

import yaml
from pydantic import ConfigDict, Field, ValidationError, model_validator

from .config_models import (AugmentParams, DDMParams, DiffusionParams, DPMParams, DynamicsPriorParams,  # noqa: F401
                            GNNParams, NetParams, RegressionParams, Section, TemplateFitParams, TrainingParams)


class ConfigError(ValueError):
    """A params file that does not match the schema (message is one line)."""


class ComputeParams(Section):
    workers: int = Field(..., ge=1, le=256, description="local worker processes for fan-out")
    dask_address: str | None = Field(..., description="Dask scheduler address (tcp://host:port); local if null")
    retries: int = Field(..., ge=0, le=10)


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


class AssetsParams(Section):
    n_patches: int = Field(..., ge=1, le=4096, description="FPS patch centres per template")
    density_kg_m3: float = Field(..., gt=0.0, le=1e5)
    thickness_m: float = Field(..., gt=0.0, le=0.05)
    specs: dict[str, GarmentSpec]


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
        _range(0.001, 2.0, "drop_height_m")(self.drop_height_m)
        if min(self.table_half_size_m) <= 0.05:
            raise ValueError(f"table_half_size_m = {list(self.table_half_size_m)} must be > 0.05 m each")
        if self.pd_iterations > self.pd_max_iterations:
            raise ValueError(f"pd_iterations = {self.pd_iterations} must be <= pd_max_iterations = "
                             f"{self.pd_max_iterations}")
        return self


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


def _range(lo_min, hi_max, name):
    def check(v):
        lo, hi = v
        if not lo_min <= lo <= hi <= hi_max:
            raise ValueError(f"{name} = {list(v)} must satisfy {lo_min} <= low <= high <= {hi_max}")
        return v
    return check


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
    dynamics_first_frames: int = Field(..., ge=0, le=100, description="frames fused at the start of each test episode")
    observations_per_shard: int = Field(..., ge=1, le=100_000)
    workspace_min_m: tuple[float, float, float]
    workspace_max_m: tuple[float, float, float]

    @model_validator(mode="after")
    def _ranges(self):
        _range(0.05, 5.0, "distance_m")(self.distance_m)
        _range(0.0, 90.0, "elevation_deg")(self.elevation_deg)
        _range(-360.0, 720.0, "azimuth_deg")(self.azimuth_deg)
        _range(0.0, 0.9, "dropout")(self.dropout)
        if any(a >= b for a, b in zip(self.workspace_min_m, self.workspace_max_m)):
            raise ValueError(f"workspace_min_m = {list(self.workspace_min_m)} must be below "
                             f"workspace_max_m = {list(self.workspace_max_m)} on every axis")
        return self


class EvaluateParams(Section):
    horizon: dict[str, int] = Field(..., description="rollout steps per garment (capped by the test episodes)")
    emd_points: int = Field(..., ge=8, le=100_000, description="vertices kept for exact EMD (same indices)")
    max_items: int = Field(..., ge=0, le=1_000_000, description="test items evaluated per table (0: all)")
    samples: int = Field(..., ge=1, le=256, description="samples per prediction of a diffusion model (DPM, DDM): "
                                                      "the first is scored, all give the mean and the spread")

    @model_validator(mode="after")
    def _positive_horizons(self):
        for g, h in self.horizon.items():
            if not 1 <= h <= 10_000:
                raise ValueError(f"horizon.{g} = {h} must be in [1, 10000]")
        return self


_TASKS = Literal["lift", "fold_corner", "fold_half", "sleeves_in", "rotate", "pull"]


class PlanParams(Section):
    """Closed-loop MPC trials in the simulator (the plan stage)."""

    tasks: dict[str, list[_TASKS]] = Field(..., description="tasks per garment (Table 2)")
    occlusions: list[Literal["self", "external", "combined"]] = Field(..., min_length=1)
    trials: int = Field(..., ge=1, le=10_000, description="seeded trials per task (occlusion types in turn)")
    fold_task: dict[str, _TASKS] = Field(..., description="the task of the system-variant, embodiment and "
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
    success_emd_mm: float = Field(..., gt=0.0, le=10_000.0)
    thresholds_mm: list[float] = Field(..., min_length=1)
    emd_points: int = Field(..., ge=8, le=100_000)

    @model_validator(mode="after")
    def _elites_fit(self):
        if self.elites > self.samples:
            raise ValueError(f"elites = {self.elites} must be <= samples = {self.samples}")
        return self


class DeployParams(Section):
    """The deploy stage's bundle and the planning service (`uniclothdiff serve`): request limits,
    the robot's workspace and table height in its base frame, planner budget caps, alignment."""

    max_points: int = Field(..., ge=16, le=10_000_000, description="points per cloud in a request")
    min_points: int = Field(..., ge=1, le=1_000_000,
                            description="fewest points of a cloud, also after the fuse.voxel_m grid")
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
        if any(a >= b for a, b in zip(self.workspace_min_m, self.workspace_max_m)):
            raise ValueError(f"workspace_min_m = {list(self.workspace_min_m)} must be below "
                             f"workspace_max_m = {list(self.workspace_max_m)} on every axis")
        if not self.workspace_min_m[2] <= self.floor_m <= self.workspace_max_m[2]:
            raise ValueError(f"floor_m = {self.floor_m} must lie within the workspace heights "
                             f"[{self.workspace_min_m[2]}, {self.workspace_max_m[2]}]")
        if self.min_points > self.max_points:
            raise ValueError(f"min_points = {self.min_points} must be <= max_points = {self.max_points}")
        _range(0.1, 10.0, "scale_range")(self.scale_range)
        if not self.scale_range[0] <= 1.0 <= self.scale_range[1]:
            raise ValueError(f"scale_range = {list(self.scale_range)} must contain 1.0")
        return self


# The sections that merge the `training:` block (each also has its own steps and batch_size).
TRAINED_SECTIONS = ("dpm", "ddm", "gnn", "template_fit")


class Params(Section):
    seed: int = Field(..., ge=0, le=2**31 - 1)
    garments: list[str] = Field(..., min_length=1)
    train_subset: float = Field(..., gt=0.0, le=1.0, description="share of the training episodes and perception "
                                "states every model trains on (the first by index; the data-scaling study, "
                                "scripts/scaling); validation and held-out sets do not change")
    compute: ComputeParams
    training: TrainingParams
    assets: AssetsParams
    simulate: SimulateParams
    fuse: FuseParams
    dpm: DPMParams
    ddm: DDMParams
    dynamics_prior: DynamicsPriorParams
    gnn: GNNParams
    template_fit: TemplateFitParams
    evaluate: EvaluateParams
    plan: PlanParams
    deploy: DeployParams

    @model_validator(mode="after")
    def _garments_have_specs(self):
        for g in self.garments:
            if g not in self.assets.specs:
                raise ValueError(f"garment {g!r} has no entry in assets.specs (known: {sorted(self.assets.specs)})")
        if len(set(self.garments)) != len(self.garments):
            raise ValueError(f"garments = {self.garments} lists a garment twice")
        return self

    @model_validator(mode="after")
    def _training_block_used(self):
        # `dvc exp run -S training.lr=...` rewrites params.yaml with every merged key written out, so the
        # new value would reach no model: a shared value that no model section holds is refused.
        for key in TrainingParams.model_fields:
            value = getattr(self.training, key)
            if all(getattr(getattr(self, kind), key) != value for kind in TRAINED_SECTIONS):
                held = ", ".join(f"{kind}.{key} = {getattr(getattr(self, kind), key)!r}" for kind in TRAINED_SECTIONS)
                raise ValueError(f"training.{key} = {value!r} is used by no model ({held}); set the models' own "
                                 f"keys (dvc exp run -S ddm.{key}=...)")
        return self


_GARMENT_KINDS = ("square", "tshirt", "longsleeve", "mesh")


def _format(err: ValidationError, source: str) -> str:
    e = err.errors()[0]
    # Pydantic puts the discriminator tag of a union member into the location; it is not a key.
    parts = [str(p) for p in e["loc"]]
    loc = ".".join(p for k, p in enumerate(parts) if not (p in _GARMENT_KINDS and k < len(parts) - 1))
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        msg = "unknown key"
    if e["type"] == "missing":
        return f"{source}: {loc}: required key is missing"
    value = e.get("input")
    shown = repr(value) if not isinstance(value, dict) else "{...}"
    if len(shown) > 60:
        shown = shown[:57] + "..."
    where = f"{loc} = {shown}" if loc else shown
    return f"{source}: {where}: {msg}"


def parse_params(data: dict, source: str = "params") -> Params:
    """Validate a params mapping; raises ConfigError with a one-line message."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping of sections, got {type(data).__name__}")
    try:
        return Params.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format(err, source)) from None


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and validate a params.yaml file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except yaml.YAMLError as err:
        line = getattr(getattr(err, "problem_mark", None), "line", None)
        raise ConfigError(f"{path}: not valid YAML" + (f" (line {line + 1})" if line is not None else "")) from None
    return parse_params(data, str(path))
