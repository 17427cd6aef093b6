"""Python client of the planning service (httpx).

    from uniclothdiff.serve.client import Client

    with Client("http://127.0.0.1:8000") as c:           # token: UNICLOTHDIFF_TOKEN or token=...
        mesh = c.estimate("cloth", points)["vertices"]     # (V, 3) numpy array
        plan = c.plan("cloth", observation={"points": points}, goal={"mesh": goal})
        plan["grasp"]["position"], plan["waypoints"]       # base frame, metres

States are dicts with exactly one of "points" (a segmented cloud) or "mesh" (template-ordered
vertices), as numpy arrays or nested lists. Large requests go as NPZ bodies automatically. A refusal
raises ServiceError with the HTTP status and the service's one-line reason.
"""
from __future__ import annotations

import os

import numpy as np

from .server import TOKEN_ENV
from .wire import JSON, NPZ, encode_json, encode_npz

# Above this many numbers in a request, the body goes as NPZ (JSON text of a float is ~20 bytes, NPZ 8).
BINARY_ABOVE = 30_000
_ARRAYS = {"vertices", "current", "waypoints", "actions", "predicted", "spread_m", "position"}


class ServiceError(RuntimeError):
    """A request the service refused (status 4xx) or could not serve."""

    def __init__(self, status: int, detail: str):
        super().__init__(f"{status}: {detail}")
        self.status, self.detail = status, detail


def _numbers(obj) -> int:
    if isinstance(obj, np.ndarray):
        return obj.size
    if isinstance(obj, dict):
        return sum(_numbers(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        nested = obj and isinstance(obj[0], (dict, list, tuple, np.ndarray))
        return sum(_numbers(v) for v in obj) if nested else len(obj)
    return 0


def _arrays(obj):
    """A response with its array fields as numpy arrays."""
    if isinstance(obj, dict):
        return {k: (np.asarray(v, dtype=np.float64) if k in _ARRAYS and v is not None else _arrays(v))
                for k, v in obj.items()}
    return obj


def _state(s) -> dict:
    if not isinstance(s, dict) or len(s) != 1 or next(iter(s)) not in ("points", "mesh"):
        raise ValueError("a state is {'points': (N, 3) cloud} or {'mesh': (V, 3) vertices}")
    k, v = next(iter(s.items()))
    return {k: np.asarray(v, dtype=np.float32 if k == "points" else np.float64)}


class Client:
    """Calls a running `uniclothdiff serve`."""

    def __init__(self, url: str = "http://127.0.0.1:8000", token: str | None = None, timeout_s: float = 120.0,
                 binary: bool | None = None):
        """binary: True always sends NPZ bodies, False always JSON, None (default) NPZ for large requests."""
        import httpx

        token = token if token is not None else os.environ.get(TOKEN_ENV)
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.binary = binary
        self._http = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s)

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def _check(self, r, arrays: bool = True) -> dict:
        if r.status_code >= 400:
            try:
                detail = r.json().get("detail", r.text)
            except ValueError:
                detail = r.text
            raise ServiceError(r.status_code, str(detail))
        return _arrays(r.json()) if arrays else r.json()

    def post(self, path: str, request: dict, arrays: bool = True) -> dict:
        """POST a request (numpy arrays allowed anywhere) as JSON or NPZ; the response (arrays as numpy arrays
        unless arrays=False: then exactly the JSON the service sent)."""
        binary = self.binary if self.binary is not None else _numbers(request) > BINARY_ABOVE
        body, ct = (encode_npz(request), NPZ) if binary else (encode_json(request), JSON)
        return self._check(self._http.post(path, content=body, headers={"Content-Type": ct}), arrays)

    def healthz(self) -> dict:
        return self._check(self._http.get("/healthz"))

    def estimate(self, garment: str, points, *, align: bool = True, uncertainty: bool = False,
                 seed: int | None = None) -> dict:
        """Mesh vertices (V, 3) of a segmented cloud (N, 3) in the robot base frame."""
        req = {"garment": garment, "points": np.asarray(points, dtype=np.float32), "align": align,
               "uncertainty": uncertainty}
        if seed is not None:
            req["seed"] = seed
        return self.post("/v1/estimate", req)

    def plan(self, garment: str, observation: dict, goal: dict, *, history=(), embodiment: str = "gripper",
             held_vertex: int | None = None, budget: dict | None = None, uncertainty: bool = False,
             uncertainty_aware: bool = False, return_states: bool = False, align: bool = True,
             seed: int | None = None) -> dict:
        """Grasp point and end-effector waypoints (base frame) from the observation towards the goal."""
        req = {"garment": garment, "observation": _state(observation), "goal": _state(goal),
               "history": [_state(h) for h in history], "embodiment": embodiment, "budget": dict(budget or {}),
               "uncertainty": uncertainty, "uncertainty_aware": uncertainty_aware, "return_states": return_states,
               "align": align}
        for key, value in (("held_vertex", held_vertex), ("seed", seed)):
            if value is not None:
                req[key] = int(value)
        return self.post("/v1/plan", req)
