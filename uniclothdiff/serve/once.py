"""`uniclothdiff plan-once`: one plan for a capture file towards a goal file, planned in this process from a
bundle (serve.engine.Engine, as the service plans) or asked of a running service (serve.client.Client),
optionally with joint positions for the waypoints (serve.trajectory, the study extra)."""
from __future__ import annotations

import json
from pathlib import Path

from ..data.npz import write_json
from .stage import plan_request, read_state_file


def plan_once(garment: str, capture: Path, goal: Path, *, bundle: Path, url: str | None, token_file: str | None,
              embodiment: str, budget: dict, seed: int | None, uncertainty: bool, states: bool,
              threads: int | None) -> dict:
    """The plan response (JSON-able) for the capture and goal files; budget holds only the options given."""
    req = plan_request(garment, read_state_file(capture), read_state_file(goal), embodiment=embodiment,
                       budget=budget or None, seed=seed, uncertainty=uncertainty or None,
                       return_states=states or None)
    if url:
        import httpx

        from .client import Client, ServiceError
        from .server import read_token

        try:
            with Client(url, token=read_token(token_file)) as client:
                return client.post("/v1/plan", req, arrays=False)
        except ServiceError as err:
            raise ValueError(f"{url}: refused with {err.status}: {err.detail}") from None
        except httpx.HTTPError as err:
            raise ValueError(f"{url}: {type(err).__name__}: {err}") from None
    from .bundle import load_bundle
    from .engine import Engine

    engine = Engine(load_bundle(bundle), threads)
    return engine.plan(engine.plan_request(req)).model_dump(mode="json")


def add_joint_trajectory(r: dict, urdf: str, ee_link: str | None, initial_qpos: str | None) -> None:
    """Joint positions for the grasp point and every waypoint of plan r (SAPIEN's Pinocchio model of urdf)."""
    from .trajectory import joint_trajectory

    qpos0 = [float(v) for v in initial_qpos.split(",")] if initial_qpos else None
    t = joint_trajectory(urdf, ee_link, [r["grasp"]["position"], *r["waypoints"]], qpos0)
    r["joint_trajectory"] = {"joints": t["joints"], "qpos": t["qpos"].tolist(),
                             "note": "first row: at the grasp point; then one row per waypoint"}


def write_plan(r: dict, out: Path | None) -> None:
    """The plan JSON to out, or to stdout without one."""
    if out:
        write_json(Path(out), r)
    else:
        print(json.dumps(r))


def summary(garment: str, r: dict, out: Path | None) -> str:
    """plan-once's one-line summary (stderr, so stdout holds the JSON alone)."""
    g = r["grasp"]
    return (f"plan-once {garment}: grasp vertex {g['vertex']} at {[round(v, 3) for v in g['position']]} m, "
            f"{len(r['waypoints'])} waypoints, cost {r['cost']:.4g}, {r['timing']['total_s']:.2f} s"
            + (f" -> {out}" if out else ""))
