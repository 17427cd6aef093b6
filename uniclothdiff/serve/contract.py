"""The OpenAPI document of a served bundle: the contract the service enforces, no more and no less.

A request the schema accepts is served (200, or 429 while busy), and one it refuses is refused
with a 4xx; tests/serve/test_contract.py runs Schemathesis' checks against a served bundle to hold
both directions. So the request schemas are built from the bundle (schema.Limits), not from the
pydantic models alone:

- `garment` is one of the bundle's garments (an enum); a plan request is one branch per garment
  (`oneOf`, discriminator `garment`) carrying that garment's vertex count (a mesh has exactly V rows),
  held-vertex range and trained embodiment;
- a point is an [x, y, z] triple inside the workspace box (deploy.workspace_min_m .. max_m), a cloud
  deploy.min_points .. max_points of them, a state exactly one of `points` or `mesh` (`oneOf`);
- history, budget and seed carry their caps (deploy.max_history, max_iterations, ...).

Every status an operation can answer is listed, each 4xx and 500 with the one error body
`{"detail": str}`. Security: with a token the bearer scheme is required; without one (a loopback
service) it is optional, `security: [{}, {HTTPBearer: []}]`, as the service then serves any request.
JSON bodies are the schema's; the NPZ form of the same request (wire.py) is described in text only, as
no JSON schema can describe a zip of arrays.
"""
from __future__ import annotations

import re
from typing import Literal

from pydantic import BaseModel

from .schema import EstimateResponse, Limits, PlanResponse
from .wire import JSON, NPZ

REF = "#/components/schemas/{model}"
SEED_MAX = 2**31 - 1
ERROR = {"type": "object", "additionalProperties": False, "required": ["detail"],
         "properties": {"detail": {"type": "string", "description": "one line naming the field and the limit"}},
         "description": "every refusal (4xx) and the bare 500"}
STATUSES = {
    400: "malformed body: not JSON, an empty body or an unreadable NPZ",
    401: "missing or wrong bearer token (`Authorization: Bearer <token>`)",
    413: "body above deploy.max_body_bytes (or an NPZ body that unpacks to more)",
    415: f"a Content-Type other than {JSON} or {NPZ}",
    422: "content this schema refuses (the detail names the field and the allowed range)",
    429: "busy: deploy.max_pending requests are already waiting; retry later",
    500: "unexpected failure (logged on the server with its traceback)",
}


class GarmentInfo(BaseModel):
    vertices: int
    history: int
    embodiment: Literal["gripper", "hand"]


class HealthLimits(BaseModel):
    max_points: int
    min_points: int
    max_body_bytes: int
    workspace_min_m: list[float]
    workspace_max_m: list[float]
    max_iterations: int
    max_samples: int
    max_horizon: int
    max_history: int


class PlanDefaults(BaseModel):
    method: str
    iterations: int
    samples: int
    horizon: int


class Health(BaseModel):
    """GET /healthz: what is served (no secret)."""

    status: Literal["ok"]
    bundle_id: str
    code_sha256: str | None
    params_sha256: str
    code_matches_bundle: bool
    device: str
    threads: int
    garments: dict[str, GarmentInfo]
    limits: HealthLimits
    plan_defaults: PlanDefaults
    auth: Literal["none", "bearer"]


def _ref(name: str) -> dict:
    return {"$ref": REF.format(model=name)}


def _key(garment: str) -> str:
    """A component-name suffix for a garment (OpenAPI allows [A-Za-z0-9._-])."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", garment)


def _optional(schema: dict, description: str) -> dict:
    """A field that may be left out or null (then the default)."""
    return {"anyOf": [schema, {"type": "null"}], "default": None, "description": description}


def _flag(default: bool, description: str) -> dict:
    return {"type": "boolean", "default": default, "description": description}


def _object(properties: dict, required: list[str], description: str) -> dict:
    return {"type": "object", "additionalProperties": False, "required": required, "properties": properties,
            "description": description}


def _rows(minimum: int, maximum: int, description: str) -> dict:
    return {"type": "array", "items": _ref("Point"), "minItems": minimum, "maxItems": maximum,
            "description": description}


def request_schemas(lim: Limits) -> dict:
    """The request components of a bundle: EstimateRequest, PlanRequest (one branch per garment) and parts."""
    axes = [{"type": "number", "minimum": lo, "maximum": hi}
            for lo, hi in zip(lim.workspace_min_m, lim.workspace_max_m)]
    seed = _optional({"type": "integer", "minimum": 0, "maximum": SEED_MAX},
                     "random seed (null: the bundle's); same request and seed, same answer")
    out = {
        "Point": {"type": "array", "prefixItems": axes, "minItems": 3, "maxItems": 3,
                  "description": "x, y, z in metres, robot base frame (z up), inside the workspace box "
                                 "deploy.workspace_min_m .. workspace_max_m"},
        "Cloud": _rows(lim.min_points, lim.max_points, "segmented cloth point cloud (N, 3), deploy.min_points .. "
                                                       "deploy.max_points rows"),
        "CloudState": _object({"points": _ref("Cloud")}, ["points"], "a state given as a segmented point cloud "
                                                                     "(estimated with the DPM)"),
        "Budget": _object({
            "method": _optional({"type": "string", "enum": ["cem", "mppi"]}, "planner (null: plan.method)"),
            "iterations": _optional({"type": "integer", "minimum": 1, "maximum": lim.max_iterations},
                                    "planner iterations, at most deploy.max_iterations (null: plan.iterations)"),
            "samples": _optional({"type": "integer", "minimum": 2, "maximum": lim.max_samples},
                                 "action samples per iteration, at most deploy.max_samples (null: plan.samples)"),
            "horizon": _optional({"type": "integer", "minimum": 1, "maximum": lim.max_horizon},
                                 "planning horizon in steps, at most deploy.max_horizon (null: plan.horizon)"),
        }, [], "planner budget overrides (default: the bundle's plan params)"),
        "EstimateRequest": _object({
            "garment": {"type": "string", "enum": sorted(lim.garments), "description": "a garment of the bundle"},
            "points": _ref("Cloud"),
            "align": _flag(True, "fit the estimate onto the cloud by scale + ICP"),
            "uncertainty": _flag(False, "also return the per-vertex spread of several DPM samples"),
            "seed": seed,
        }, ["garment", "points"], "POST /v1/estimate: a segmented point cloud -> template-ordered mesh vertices"),
    }
    branches = {}
    for g, gl in sorted(lim.garments.items()):
        k = _key(g)
        out[f"Mesh.{k}"] = _rows(gl.n_vertices, gl.n_vertices, f"{g}'s mesh vertices (V = {gl.n_vertices}, 3) in "
                                                              f"template order")
        out[f"MeshState.{k}"] = _object({"mesh": _ref(f"Mesh.{k}")}, ["mesh"], "a state given as mesh vertices")
        out[f"State.{k}"] = {"oneOf": [_ref("CloudState"), _ref(f"MeshState.{k}")],
                             "description": "a cloth state: exactly one of points (a cloud) or mesh (vertices)"}
        state = _ref(f"State.{k}")
        out[f"PlanRequest.{k}"] = _object({
            "garment": {"type": "string", "enum": [g]},
            "observation": state,
            "goal": state,
            "history": {"type": "array", "items": state, "maxItems": lim.max_history, "default": [],
                        "description": "earlier observations, oldest first, at most deploy.max_history; each cloud "
                                       "is estimated from the state before it and the current one from the last, "
                                       "so every entry counts, not only the DDM's history"},
            "embodiment": _optional({"type": "string", "enum": [gl.embodiment]},
                                    f"the grasp {g}'s DDM was trained for (null: that one)"),
            "held_vertex": _optional({"type": "integer", "minimum": 0, "maximum": gl.n_vertices - 1},
                                     "vertex held now: kept until it is within plan.regrasp_m of its goal"),
            "budget": _ref("Budget"),
            "uncertainty": _flag(False, "per-vertex spread of several DDM samples of the plan"),
            "uncertainty_aware": _flag(False, "penalise the predicted spread while planning (slower)"),
            "return_states": _flag(False, "include the predicted states (T, V, 3)"),
            "align": _flag(True, "fit estimates from clouds onto their clouds by scale + ICP"),
            "seed": seed,
        }, ["garment", "observation", "goal"], f"POST /v1/plan for {g}")
        branches[g] = REF.format(model=f"PlanRequest.{k}")
    out["PlanRequest"] = {"oneOf": [{"$ref": r} for r in branches.values()],
                          "discriminator": {"propertyName": "garment", "mapping": branches},
                          "description": "POST /v1/plan: observation + goal -> grasp point and end-effector waypoints"}
    return out


def _model_schemas(*models) -> dict:
    """JSON schemas of pydantic models and their parts, as components."""
    comps = {}
    for model in models:
        s = model.model_json_schema(ref_template=REF, mode="serialization")
        comps.update(s.pop("$defs", {}))
        comps[model.__name__] = s
    return comps


def _responses(ok: str, statuses: list[int]) -> dict:
    out = {"200": {"description": "OK", "content": {JSON: {"schema": _ref(ok)}}}}
    for status in statuses:
        out[str(status)] = {"description": STATUSES[status], "content": {JSON: {"schema": _ref("Error")}}}
    return out


def _post(operation: str, summary: str, request: str, response: str, statuses: list[int], security: list) -> dict:
    return {"operationId": operation, "summary": summary, "security": security,
            "description": f"The body is JSON (this schema) or, for large clouds, the same request as {NPZ}: a zip of "
                           ".npy members, `request` (a 0-d string holding the non-array fields as JSON) and one member "
                           "per array at its dotted path (`points`, `observation.points`, `history.0.mesh`).",
            "requestBody": {"required": True, "content": {JSON: {"schema": _ref(request)}}},
            "responses": _responses(response, statuses)}


def openapi_document(limits: Limits, title: str, description: str, version: str, token: bool) -> dict:
    """The OpenAPI 3.1 document of the service over a bundle's limits; token: whether a bearer token is required."""
    bearer = {"HTTPBearer": []}
    security = [bearer] if token else [{}, bearer]
    statuses = [400, *([401] if token else []), 413, 415, 422, 429, 500]
    auth = ("required on /v1: the token from UNICLOTHDIFF_TOKEN or --token-file" if token else
            "not required: this service runs on loopback without a token (a bearer header is ignored)")
    return {
        "openapi": "3.1.0",
        "info": {"title": title, "description": description, "version": version},
        "paths": {
            "/healthz": {"get": {"operationId": "healthz", "summary": "bundle id, code and params hashes, garments, "
                                 "device, limits (no authentication)", "security": [{}],
                                 "responses": _responses("Health", [500])}},
            "/v1/estimate": {"post": _post("estimate", "segmented point cloud + garment -> template-ordered mesh "
                                           "vertices (scale + ICP aligned)", "EstimateRequest", "EstimateResponse",
                                           statuses, security)},
            "/v1/plan": {"post": _post("plan", "observation + goal -> grasp point and end-effector waypoints (base "
                                       "frame)", "PlanRequest", "PlanResponse", statuses, security)},
        },
        "components": {
            "schemas": {"Error": ERROR, **request_schemas(limits),
                        **_model_schemas(EstimateResponse, PlanResponse, Health)},
            "securitySchemes": {"HTTPBearer": {"type": "http", "scheme": "bearer",
                                               "description": f"bearer token: {auth}"}},
        },
    }
