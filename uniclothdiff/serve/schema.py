"""Requests and responses of the planning service, and their validation.

Every request is checked before any model runs: types (strict: no "1.0" for a number, no 1 for a
flag, no true for a coordinate), array shapes, finiteness, point counts, the workspace box, known
garment and embodiment, budget caps. A failure is a RequestError with an HTTP status (400 malformed
body, 413 too large, 415 unsupported body type, 422 invalid content) and a one-line reason naming the
field. These rules are exactly what the published OpenAPI schema says (contract.py): a request that
the schema accepts is served, one it refuses is refused here.

Arrays are nested JSON lists (or members of an NPZ body, see wire.py); (N, 3) rows are x, y, z in
metres in the robot base frame (z up).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer, ValidationError,
                      ValidationInfo, WithJsonSchema, model_validator)
from pydantic_core import PydanticCustomError


class RequestError(ValueError):
    """A request the service refuses: HTTP status and a one-line reason."""

    def __init__(self, status: int, detail: str):
        super().__init__(detail)
        self.status, self.detail = status, one_line(detail)


def one_line(text: str, limit: int = 300) -> str:
    """Collapse whitespace and cut long text: details never span lines or echo megabytes back."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _xyz(value):
    """(N, 3) float64 from nested lists or an array: numbers only, finite, non-empty."""
    if isinstance(value, np.ndarray):
        arr = value
    elif isinstance(value, list):
        try:
            arr = np.array(value)
        except (ValueError, TypeError, OverflowError):
            raise PydanticCustomError("xyz", "expected an (N, 3) array of numbers; got nested lists of unequal "
                                             "lengths") from None
        if arr.dtype.kind in "iuf" and arr.ndim == 2 and _has_bool(value):  # numpy reads true as 1
            raise PydanticCustomError("xyz", "expected an (N, 3) array of numbers; got booleans")
    else:
        raise PydanticCustomError("xyz", "expected an (N, 3) array of numbers; got {kind}",
                                  {"kind": type(value).__name__})
    if arr.size == 0:
        raise PydanticCustomError("xyz", "expected an (N, 3) array of numbers; got an empty array")
    if arr.dtype.kind not in "iuf":
        what = {"U": "strings", "S": "bytes", "O": "null, objects or out-of-range numbers", "b": "booleans",
                "c": "complex numbers"}.get(arr.dtype.kind, str(arr.dtype))
        raise PydanticCustomError("xyz", "expected an (N, 3) array of numbers; got {what}", {"what": what})
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PydanticCustomError("xyz", "expected an (N, 3) array of numbers; got shape {shape}",
                                  {"shape": str(tuple(arr.shape))})
    arr = arr.astype(np.float64)
    bad = int((~np.isfinite(arr)).any(axis=1).sum())
    if bad:
        raise PydanticCustomError("xyz", "{bad} of {n} rows hold NaN or infinite values", {"bad": bad, "n": len(arr)})
    return arr


def _has_bool(rows: list) -> bool:
    """Whether a list of rows holds a JSON true / false (at C speed: a set of element types)."""
    return bool in set(map(type, itertools.chain.from_iterable(rows)))


def _tolist(a):
    return None if a is None else np.asarray(a).tolist()


_XYZ_SCHEMA = {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
               "description": "(N, 3) x, y, z rows, metres, robot base frame"}
XYZ = Annotated[np.ndarray, BeforeValidator(_xyz), PlainSerializer(_tolist), WithJsonSchema(_XYZ_SCHEMA)]


def _out(schema: dict):
    """An output array field: serialised as nested lists, documented with the given JSON schema."""
    return Annotated[np.ndarray, PlainSerializer(_tolist), WithJsonSchema(schema)]


_NUM = {"type": "number"}
Vec3 = _out({"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3})
Rows3 = _out({"type": "array", "items": {"type": "array", "items": _NUM}, "description": "(N, 3) rows, m"})
Rows = _out({"type": "array", "items": {"type": "array", "items": _NUM}})
Frames3 = _out({"type": "array", "items": {"type": "array", "items": {"type": "array", "items": _NUM}},
                "description": "(T, V, 3) predicted vertices per step, m"})
Values = _out({"type": "array", "items": _NUM})


# ----------------------------------------------------------------------------- limits


@dataclass(frozen=True)
class GarmentLimits:
    n_vertices: int
    history: int
    embodiment: str  # the grasp the bundle's DDM was trained with


@dataclass(frozen=True)
class Limits:
    """What a request is checked against: the bundle's garments and its deploy params."""

    garments: dict  # name -> GarmentLimits
    max_points: int
    min_points: int
    workspace_min_m: tuple
    workspace_max_m: tuple
    max_history: int
    max_iterations: int
    max_samples: int
    max_horizon: int

    @classmethod
    def of(cls, bundle) -> "Limits":
        d = bundle.deploy
        return cls({g: GarmentLimits(m.n_vertices, m.history, m.embodiment) for g, m in bundle.garments.items()},
                   d.max_points, d.min_points, tuple(d.workspace_min_m), tuple(d.workspace_max_m), d.max_history,
                   d.max_iterations, d.max_samples, d.max_horizon)


def _limits(info: ValidationInfo) -> Limits | None:
    return (info.context or {}).get("limits")


def _fail(kind: str, msg: str):
    return PydanticCustomError(kind, msg)


def _check_cloud(name: str, pts: np.ndarray, lim: Limits) -> None:
    if len(pts) > lim.max_points:
        raise _fail("value_error", f"{name}: {len(pts)} points, more than deploy.max_points = {lim.max_points}")
    if len(pts) < lim.min_points:
        raise _fail("value_error", f"{name}: {len(pts)} points, fewer than deploy.min_points = {lim.min_points}")


def _check_workspace(name: str, xyz: np.ndarray, lim: Limits) -> None:
    lo, hi = np.asarray(lim.workspace_min_m), np.asarray(lim.workspace_max_m)
    outside = ((xyz < lo) | (xyz > hi)).any(axis=1)
    if outside.any():
        raise _fail("value_error", f"{name}: {int(outside.sum())} of {len(xyz)} rows lie outside the workspace box "
                                   f"{lo.tolist()} .. {hi.tolist()} m (deploy.workspace_min_m/max_m; robot base "
                                   f"frame, metres?)")


def _check_garment(garment: str, lim: Limits) -> GarmentLimits:
    if garment not in lim.garments:
        raise _fail("value_error", f"garment: {garment!r} is not in this bundle "
                                   f"(has: {', '.join(sorted(lim.garments))})")
    return lim.garments[garment]


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, arbitrary_types_allowed=True, frozen=True)


def _integral(value):
    """An integral JSON number (6.0) as its int: JSON Schema's `integer` admits it; 6.5, "6" and true stay refused."""
    return int(value) if type(value) is float and value.is_integer() else value


Int = Annotated[int, BeforeValidator(_integral)]
Seed = Annotated[Int, Field(ge=0, le=2**31 - 1, description="random seed (default: the bundle's); same request "
                                                            "and seed, same answer")]
Garment = Annotated[str, Field(min_length=1, max_length=64, description="a garment of the bundle (see /healthz)")]


_ONE_STATE = "give exactly one of points (a cloud) or mesh (template-ordered vertices)"


class State(_Request):
    """A cloth state: a segmented point cloud (estimated with the DPM) or template-ordered mesh vertices."""

    points: XYZ | None = Field(None, description="segmented cloth point cloud (N, 3)")
    mesh: XYZ | None = Field(None, description="mesh vertices (V, 3) in template order")

    @model_validator(mode="before")
    @classmethod
    def _one_key(cls, data):
        if isinstance(data, dict) and len({"points", "mesh"} & set(data)) != 1:  # also no `"mesh": null` beside
            raise _fail("value_error", _ONE_STATE)
        return data

    @model_validator(mode="after")
    def _exactly_one(self):
        if (self.points is None) == (self.mesh is None):
            raise _fail("value_error", _ONE_STATE)
        return self

    def check(self, name: str, g: GarmentLimits, lim: Limits) -> None:
        if self.points is not None:
            _check_cloud(f"{name}.points", self.points, lim)
            _check_workspace(f"{name}.points", self.points, lim)
        else:
            if len(self.mesh) != g.n_vertices:
                raise _fail("value_error", f"{name}.mesh: {len(self.mesh)} vertices, the garment's template has "
                                           f"{g.n_vertices}")
            _check_workspace(f"{name}.mesh", self.mesh, lim)


class EstimateRequest(_Request):
    """POST /v1/estimate: a segmented point cloud -> template-ordered mesh vertices."""

    garment: Garment
    points: XYZ = Field(..., description="segmented cloth point cloud (N, 3)")
    align: bool = Field(True, description="fit the estimate onto the cloud by scale + ICP")
    uncertainty: bool = Field(False, description="also return the per-vertex spread of several DPM samples")
    seed: Seed | None = None

    @model_validator(mode="after")
    def _limits(self, info: ValidationInfo):
        lim = _limits(info)
        if lim is not None:
            _check_garment(self.garment, lim)
            _check_cloud("points", self.points, lim)
            _check_workspace("points", self.points, lim)
        return self


class Budget(_Request):
    """Planner budget overrides (default: the bundle's plan params), capped by deploy.max_*."""

    method: Literal["cem", "mppi"] | None = None
    iterations: Int | None = Field(None, ge=1)
    samples: Int | None = Field(None, ge=2)
    horizon: Int | None = Field(None, ge=1)


class PlanRequest(_Request):
    """POST /v1/plan: observation + goal -> grasp point and end-effector waypoints."""

    garment: Garment
    observation: State = Field(..., description="the current state")
    history: list[State] = Field(default_factory=list, max_length=64,
                                 description="earlier observations, oldest first (optional); each cloud is "
                                             "estimated from the state before it, the current one from the last")
    goal: State = Field(..., description="the goal state")
    embodiment: Literal["gripper", "hand"] | None = Field(None, description="the grasp the garment's DDM was "
                                                                         "trained for (default: that one)")
    held_vertex: Int | None = Field(None, ge=0, description="vertex held now: kept until it is near its goal")
    budget: Budget = Budget()
    uncertainty: bool = Field(False, description="per-vertex spread of several DDM samples of the plan")
    uncertainty_aware: bool = Field(False, description="penalise the predicted spread while planning (slower)")
    return_states: bool = Field(False, description="include the predicted states (T, V, 3)")
    align: bool = Field(True, description="fit estimates from clouds onto their clouds by scale + ICP")
    seed: Seed | None = None

    @model_validator(mode="after")
    def _limits(self, info: ValidationInfo):
        lim = _limits(info)
        if lim is None:
            return self
        g = _check_garment(self.garment, lim)
        if len(self.history) > lim.max_history:
            raise _fail("value_error", f"history: {len(self.history)} observations, at most deploy.max_history = "
                                       f"{lim.max_history}")
        self.observation.check("observation", g, lim)
        for k, h in enumerate(self.history):
            h.check(f"history.{k}", g, lim)
        self.goal.check("goal", g, lim)
        if self.embodiment is not None and self.embodiment != g.embodiment:
            raise _fail("value_error", f"embodiment: {self.embodiment!r} is not what the bundle's {self.garment} DDM "
                                       f"was trained for ({g.embodiment!r}; retrain with simulate.embodiment: "
                                       f"{self.embodiment} to plan for it)")
        if self.held_vertex is not None and self.held_vertex >= g.n_vertices:
            raise _fail("value_error", f"held_vertex: {self.held_vertex} is not a vertex of the template "
                                       f"(0 .. {g.n_vertices - 1})")
        for key, cap in (("iterations", lim.max_iterations), ("samples", lim.max_samples),
                         ("horizon", lim.max_horizon)):
            v = getattr(self.budget, key)
            if v is not None and v > cap:
                raise _fail("value_error", f"budget.{key}: {v} is above deploy.max_{key} = {cap}")
        return self


def validate(model: type[BaseModel], obj, limits: Limits):
    """obj (decoded body) as a request model, or RequestError 422 naming the field."""
    if not isinstance(obj, dict):
        raise RequestError(422, f"body: expected a JSON object with the request's fields, got {type(obj).__name__}")
    try:
        return model.model_validate(obj, context={"limits": limits})
    except ValidationError as err:
        e = err.errors(include_url=False)[0]
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "missing":
            msg = "required field is missing"
        raise RequestError(422, f"{loc}: {msg}" if loc else msg) from None


# ----------------------------------------------------------------------------- responses


class _Response(BaseModel):
    model_config = ConfigDict(arbitrary_types_allowed=True)


class Alignment(_Response):
    applied: bool
    scale: float
    rotation_deg: float
    translation_m: float
    rotation_refused: bool
    cloud_distance_before_m: float = Field(description="mean distance of the cloud's points to the estimate, m")
    cloud_distance_after_m: float = Field(description="the same after alignment (equal when not applied)")


class Timing(_Response):
    queue_s: float = Field(description="waiting for the engine (requests are served one at a time)")
    estimate_s: float = Field(description="DPM estimates and their alignment")
    plan_s: float = Field(0.0, description="planner (and uncertainty samples)")
    total_s: float = Field(description="inside the engine, queue excluded")


class EstimateResponse(_Response):
    bundle_id: str
    garment: str
    seed: int
    vertices: Rows3 = Field(description="(V, 3) template-ordered vertices, m, base frame")
    points_used: int = Field(description="distinct points after the voxel grid")
    alignment: Alignment | None
    spread_m: Values | None = Field(None, description="(V,) per-vertex spread of the DPM samples, m")
    timing: Timing


class Grasp(_Response):
    vertex: int = Field(description="template vertex to grasp")
    position: Vec3 = Field(description="where it is now (the estimate), m, base frame")
    vertices: list[int] = Field(description="every vertex the grasp holds (a hand: those within its radius)")


class PlanBudget(_Response):
    method: str
    iterations: int
    samples: int
    horizon: int


class Uncertainty(_Response):
    samples: int
    spread_m: Rows = Field(description="(T, V) per-vertex spread per step: sqrt of the summed per-axis variance, m")
    final_mean_spread_m: float


class PlanResponse(_Response):
    bundle_id: str
    garment: str
    embodiment: str
    seed: int
    grasp: Grasp
    waypoints: Rows3 = Field(description="(T, 3) absolute end-effector positions after each action, m, base frame")
    actions: Rows3 = Field(description="(T, 3) end-effector displacement per step, m")
    cost: float
    costs_per_iteration: list[float | None] = Field(description="best cost of each iteration (null: diverged)")
    budget: PlanBudget
    current: Rows3 = Field(description="(V, 3) the current state the plan starts from (estimate or given mesh)")
    alignment: Alignment | None = Field(None, description="of the observation's estimate (clouds only)")
    predicted: Frames3 | None = None
    uncertainty: Uncertainty | None = None
    timing: Timing
