"""The real service on a loopback port: round trips, hostile requests, the token, concurrency."""
import io
import json
import threading
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import httpx
import numpy as np
import pytest
from serve_helpers import MAX_BODY, MAX_POINTS

from uniclothdiff.serve.app import create_app
from uniclothdiff.serve.client import Client, ServiceError
from uniclothdiff.serve.engine import Engine
from uniclothdiff.serve.server import BackgroundServer
from uniclothdiff.serve.wire import NPZ, encode_npz

TOKEN = "t0ken-for-the-tests-0123456789"


def plan_body(study, **extra):
    return {"garment": "cloth", "observation": {"points": study.cloud}, "goal": {"mesh": study.goal}, **extra}


def same_plan(a: dict, b: dict) -> bool:
    return (a["grasp"]["vertex"] == b["grasp"]["vertex"] and np.array_equal(a["waypoints"], b["waypoints"])
            and np.array_equal(a["actions"], b["actions"]) and a["cost"] == b["cost"]
            and np.array_equal(a["current"], b["current"]))


def test_healthz_names_the_bundle_its_code_and_params_hashes_garments_and_device_and_no_secret(url, engine):
    h = httpx.get(f"{url}/healthz").json()
    assert h["status"] == "ok" and h["bundle_id"] == engine.bundle.bundle_id and h["device"] == "cpu"
    m = engine.bundle.manifest
    assert h["code_sha256"] == m["code_sha256"] and len(m["code_sha256"]) == 64 and h["code_matches_bundle"] is True
    assert h["params_sha256"] == m["params_sha256"] and "commit" not in h
    other = replace(engine.bundle, manifest={**m, "code_sha256": "0" * 64})  # a bundle built by other code
    assert Engine(other).health()["code_matches_bundle"] is False
    assert h["garments"]["cloth"] == {"vertices": 64, "history": 2, "embodiment": "gripper"}
    assert h["auth"] == "none" and h["limits"]["max_points"] == MAX_POINTS
    docs = httpx.get(f"{url}/docs")
    assert docs.status_code == 200 and "swagger" in docs.text.lower()
    spec = httpx.get(f"{url}/openapi.json").json()
    assert {"/v1/plan", "/v1/estimate", "/healthz"} <= set(spec["paths"])
    assert "PlanRequest" in spec["components"]["schemas"] and "State.cloth" in spec["components"]["schemas"]


def test_an_estimate_round_trips_as_json_and_as_npz_with_the_in_process_result(url, engine, study):
    local = engine.estimate(engine.estimate_request({"garment": "cloth", "points": study.cloud}))
    with Client(url, binary=False) as c:
        as_json = c.estimate("cloth", study.cloud)
    with Client(url, binary=True) as c:
        as_npz = c.estimate("cloth", study.cloud)
    for r in (as_json, as_npz):
        assert r["vertices"].shape == (64, 3)
        np.testing.assert_array_equal(r["vertices"], local.vertices)
        assert r["alignment"]["applied"] == local.alignment.applied and r["points_used"] == local.points_used
    with Client(url) as c:
        r = c.estimate("cloth", study.cloud, uncertainty=True, align=False)
    assert r["alignment"] is None and r["spread_m"].shape == (64,) and (r["spread_m"] > 0).all()


def test_a_plan_round_trips_from_a_cloud_and_from_a_mesh(url, engine, study):
    local = engine.plan(engine.plan_request(plan_body(study))).model_dump(mode="json")
    with Client(url) as c:
        from_cloud = c.plan("cloth", {"points": study.cloud}, {"mesh": study.goal})
        from_mesh = c.plan("cloth", {"mesh": study.now}, {"points": study.goal_cloud}, uncertainty=True,
                           return_states=True, budget={"iterations": 2, "samples": 4, "horizon": 3})
    assert same_plan(from_cloud, {k: np.asarray(v) if k != "grasp" else v for k, v in local.items()})
    p = engine.bundle.plan
    assert from_cloud["budget"] == {"method": p.method, "iterations": p.iterations, "samples": p.samples,
                                    "horizon": p.horizon}
    assert from_mesh["budget"]["horizon"] == 3 and from_mesh["waypoints"].shape == (3, 3)
    assert from_mesh["predicted"].shape == (3, 64, 3) and from_mesh["uncertainty"]["spread_m"].shape == (3, 64)
    np.testing.assert_array_equal(from_mesh["current"], study.now)  # a mesh observation is used as given
    g = from_mesh["grasp"]
    np.testing.assert_array_equal(g["position"], study.now[g["vertex"]])
    # Waypoints: absolute end-effector positions, the grasp point plus the summed actions.
    np.testing.assert_allclose(from_mesh["waypoints"], g["position"] + np.cumsum(from_mesh["actions"], axis=0),
                               atol=1e-12)
    assert np.linalg.norm(from_mesh["actions"], axis=1).max() <= engine.bundle.simulate.action_max_m + 1e-9
    for key in ("estimate_s", "plan_s", "total_s", "queue_s"):
        assert from_mesh["timing"][key] >= 0


def test_history_and_a_held_vertex_are_used(url, study):
    with Client(url) as c:
        far = c.plan("cloth", {"mesh": study.now}, {"mesh": study.goal}, history=[{"points": study.cloud}],
                     held_vertex=5)
        near_goal = study.goal.copy()
        near_goal[5] = study.now[5]  # the held vertex is already at its goal: the planner picks another
        regrasp = c.plan("cloth", {"mesh": study.now}, {"mesh": near_goal}, held_vertex=5, seed=3)
    assert far["grasp"]["vertex"] == 5
    assert regrasp["grasp"]["vertex"] != 5


def _bomb() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("observation.points.npy", b"\0" * (2 * MAX_BODY))  # unpacks to twice the body limit
    return buf.getvalue()


def _pickled() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        b = io.BytesIO()
        np.save(b, np.array([{"x": 1}], dtype=object), allow_pickle=True)
        zf.writestr("observation.points.npy", b.getvalue())
    return buf.getvalue()


def _hostile(study):
    """(name, path, body bytes or JSON-able object, content type, expected status)."""
    ok = plan_body(study)
    lst = lambda a: np.asarray(a).tolist()  # noqa: E731
    obs = lambda pts: {**{k: v for k, v in ok.items()}, "observation": {"points": pts}}  # noqa: E731
    huge = np.tile(study.cloud, (10 * MAX_POINTS // len(study.cloud), 1))
    same = np.repeat(study.cloud[:1], 200, axis=0)
    j = "application/json"
    return [
        ("not json", "/v1/plan", b"{garment: cloth", j, 400),
        ("top level array", "/v1/plan", [1, 2, 3], j, 422),
        ("text body", "/v1/plan", b"hello", "text/plain", 415),
        ("empty body", "/v1/estimate", b"", j, 400),
        ("deep nesting", "/v1/plan", b"[" * 50_000 + b"]" * 50_000, j, 400),
        ("missing garment", "/v1/estimate", {"points": lst(study.cloud)}, j, 422),
        ("unknown garment", "/v1/plan", {**ok, "garment": "sock"}, j, 422),
        ("points (N, 2)", "/v1/plan", obs(lst(study.cloud[:, :2])), j, 422),
        ("points (N, 3, 1)", "/v1/plan", obs(lst(study.cloud[:, :, None])), j, 422),
        ("NaN point", "/v1/plan", _dumps(obs(lst(study.cloud[:-1]) + [[0.0, 0.0, float("nan")]])), j, 422),
        ("inf point", "/v1/estimate", _dumps({"garment": "cloth", "points": [[0, 0, float("inf")]] * 64}),
         j, 422),
        ("empty cloud", "/v1/plan", obs([]), j, 422),
        ("strings", "/v1/plan", obs([["0.1", "0.2", "0.0"]] * 64), j, 422),
        ("nulls", "/v1/estimate", {"garment": "cloth", "points": [[0, 0, None]] * 64}, j, 422),
        ("ragged rows", "/v1/plan", obs([[0, 0, 0], [0, 0]] * 40), j, 422),
        ("points not a list", "/v1/plan", obs({"x": 1}), j, 422),
        ("ten times the point limit", "/v1/plan", encode_npz(obs(huge)), NPZ, 422),  # the schema's maxItems
        ("body over the limit", "/v1/estimate", b" " * (MAX_BODY + 1), j, 413),
        ("too few points", "/v1/plan", obs(lst(study.cloud[:10])), j, 422),
        ("a coordinate true", "/v1/estimate", {"garment": "cloth", "points": [[True, 0, 0.1]] + lst(same)}, j, 422),
        ("seed 5.5", "/v1/plan", {**ok, "seed": 5.5}, j, 422),
        ("goal mesh and a null points", "/v1/plan", {**ok, "goal": {"mesh": lst(study.goal), "points": None}}, j,
         422),
        ("outside the workspace", "/v1/plan", obs(lst(study.cloud + [0, 0, 3.0])), j, 422),
        ("millimetres not metres", "/v1/estimate", {"garment": "cloth", "points": lst(study.cloud * 1000)}, j, 422),
        ("seed as a string", "/v1/plan", {**ok, "seed": "5"}, j, 422),
        ("flag as a number", "/v1/plan", {**ok, "uncertainty": 1}, j, 422),
        ("unknown field", "/v1/plan", {**ok, "speed": "max"}, j, 422),
        ("goal with wrong vertex count", "/v1/plan", {**ok, "goal": {"mesh": lst(study.goal[:-1])}}, j, 422),
        ("points and mesh at once", "/v1/plan", {**ok, "goal": {"mesh": lst(study.goal), "points": lst(study.cloud)}},
         j, 422),
        ("no state", "/v1/plan", {**ok, "goal": {}}, j, 422),
        ("unknown embodiment", "/v1/plan", {**ok, "embodiment": "tentacle"}, j, 422),
        ("untrained embodiment", "/v1/plan", {**ok, "embodiment": "hand"}, j, 422),
        ("budget over the cap", "/v1/plan", {**ok, "budget": {"samples": 10_000}}, j, 422),
        ("negative budget", "/v1/plan", {**ok, "budget": {"iterations": -1}}, j, 422),
        ("held vertex out of range", "/v1/plan", {**ok, "held_vertex": 64}, j, 422),
        ("history too long", "/v1/plan", {**ok, "history": [{"mesh": lst(study.now)}] * 9}, j, 422),
        ("npz garbage", "/v1/plan", b"PK\x03\x04 not really", NPZ, 400),
        ("npz pickle", "/v1/plan", _pickled(), NPZ, 400),
        ("npz zip bomb", "/v1/plan", _bomb(), NPZ, 413),
    ]


def test_what_the_schema_admits_is_served_even_where_pydantic_alone_would_refuse(url, study):
    """JSON Schema's integer admits 6.0; a cloud the voxel grid collapses to one point is still a cloud of N rows;
    an omitted embodiment is the garment's own."""
    one = np.repeat(study.cloud[:1], 200, axis=0).tolist()
    r = _send(url, "/v1/estimate", {"garment": "cloth", "points": one, "seed": 3.0}, "application/json")
    assert r.status_code == 200 and r.json()["points_used"] == 1 and r.json()["seed"] == 3, r.text
    body = {"garment": "cloth", "observation": {"mesh": study.now.tolist()}, "goal": {"mesh": study.goal.tolist()},
            "budget": {"iterations": 1.0, "samples": None}, "held_vertex": 5.0, "embodiment": None}
    r = _send(url, "/v1/plan", body, "application/json")
    assert r.status_code == 200 and r.json()["budget"]["iterations"] == 1 and r.json()["embodiment"] == "gripper"
    assert r.json()["grasp"]["vertex"] == 5


def _dumps(obj) -> bytes:
    """JSON as Python writes it (NaN and Infinity allowed), numpy arrays as lists."""
    return json.dumps(obj, default=lambda a: np.asarray(a).tolist()).encode()


def _send(url, path, body, ct, headers=None):
    content = body if isinstance(body, bytes) else _dumps(body)
    return httpx.post(f"{url}{path}", content=content, headers={"Content-Type": ct, **(headers or {})}, timeout=60)


def test_malformed_and_hostile_requests_get_the_right_4xx_with_a_one_line_reason(url, study):
    cases = _hostile(study)
    assert len(cases) >= 20
    for name, path, body, ct, status in cases:
        r = _send(url, path, body, ct)
        detail = r.json()["detail"]
        assert r.status_code == status, (name, r.status_code, detail)
        assert isinstance(detail, str) and detail and "\n" not in detail and len(detail) <= 300, (name, detail)
    assert httpx.get(f"{url}/v1/plan").status_code == 405
    assert httpx.get(f"{url}/nothing").status_code == 404
    # Still up and still right.
    assert httpx.get(f"{url}/healthz").json()["status"] == "ok"
    with Client(url) as c:
        assert c.plan("cloth", {"points": study.cloud}, {"mesh": study.goal})["waypoints"].shape[1] == 3


def test_reasons_name_the_field_and_the_limit(url, study):
    ok = plan_body(study)
    r = _send(url, "/v1/plan", {**ok, "budget": {"samples": 10_000}}, "application/json")
    assert r.json()["detail"] == "budget.samples: 10000 is above deploy.max_samples = 32"
    r = _send(url, "/v1/plan", {**ok, "observation": {"points": np.asarray(study.cloud[:, :2]).tolist()}},
              "application/json")
    assert r.json()["detail"].startswith("observation.points: expected an (N, 3) array of numbers; got shape (512, 2)")
    with Client(url) as c, pytest.raises(ServiceError, match="garment: 'sock' is not in this bundle") as err:
        c.estimate("sock", study.cloud)
    assert err.value.status == 422


def test_a_token_is_required_on_v1_when_configured(engine, study):
    with BackgroundServer(create_app(engine, TOKEN)) as u:
        body = {"garment": "cloth", "points": study.cloud.tolist()}
        assert _send(u, "/v1/estimate", body, "application/json").status_code == 401
        r = _send(u, "/v1/estimate", body, "application/json", {"Authorization": "Bearer wrong"})
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer" and "\n" not in r.json()["detail"]
        assert _send(u, "/v1/estimate", body, "application/json", {"Authorization": TOKEN}).status_code == 401
        assert _send(u, "/v1/estimate", body, "application/json",
                     {"Authorization": f"Bearer {TOKEN}"}).status_code == 200
        h = httpx.get(f"{u}/healthz")
        assert h.status_code == 200 and h.json()["auth"] == "bearer" and TOKEN not in h.text
        with Client(u, token=TOKEN) as c:
            assert c.plan("cloth", {"mesh": study.now}, {"mesh": study.goal})["grasp"]["vertex"] >= 0
        with Client(u, token="") as c, pytest.raises(ServiceError) as err:
            c.estimate("cloth", study.cloud)
        assert err.value.status == 401


def test_twenty_concurrent_plans_all_succeed_with_the_sequential_results(url, study):
    seeds = [k % 5 for k in range(20)]

    def one(seed):
        with Client(url) as c:
            return c.plan("cloth", {"points": study.cloud}, {"mesh": study.goal}, seed=seed)

    sequential = [one(s) for s in seeds[:5]]
    with ThreadPoolExecutor(20) as pool:
        concurrent = list(pool.map(one, seeds))
    assert all(same_plan(r, sequential[s]) for r, s in zip(concurrent, seeds))
    assert len({r["grasp"]["vertex"] for r in sequential} | {float(r["cost"]) for r in sequential}) > 1


def test_more_waiting_requests_than_allowed_get_429(engine, study):
    busy = Engine(replace(engine.bundle, deploy=engine.bundle.deploy.model_copy(update={"max_pending": 1})))
    entered, estimate = threading.Event(), busy.estimate
    busy.estimate = lambda req: entered.set() or estimate(req)
    results = []
    with BackgroundServer(create_app(busy)) as u:
        body = {"garment": "cloth", "points": study.cloud.tolist()}
        busy._lock.acquire()  # the engine is busy: the first request waits, the second is turned away
        try:
            first = threading.Thread(target=lambda: results.append(_send(u, "/v1/estimate", body, "application/json")))
            first.start()
            assert entered.wait(30)
            second = _send(u, "/v1/estimate", body, "application/json")
            assert second.status_code == 429 and "busy" in second.json()["detail"]
        finally:
            busy._lock.release()
        first.join(30)
    assert results[0].status_code == 200


def test_a_streamed_body_over_the_limit_is_refused_while_it_arrives(url):
    chunks = iter([b"[" + b" " * (MAX_BODY // 2)] * 3)  # no Content-Length: chunked transfer
    r = httpx.post(f"{url}/v1/plan", content=chunks, headers={"Content-Type": "application/json"}, timeout=30)
    assert r.status_code == 413 and "deploy.max_body_bytes" in r.json()["detail"]
    assert httpx.get(f"{url}/healthz").status_code == 200


def test_the_serve_arrangement_runs_the_model_work_on_one_thread_with_the_same_answers(engine, study):
    from uniclothdiff.serve.server import Service

    service = Service(engine, create_app(engine), port=0, log_level="warning")
    seen, plan = set(), engine._plan
    engine._plan = lambda req, queued: seen.add(threading.current_thread().name) or plan(req, queued)
    runner = threading.Thread(target=service.run, name="model-thread", daemon=True)
    try:
        runner.start()
        for _ in range(500):
            if service.server.started:
                break
            threading.Event().wait(0.02)

        def one(seed):
            with Client(service.url) as c:
                return c.plan("cloth", {"points": study.cloud}, {"mesh": study.goal}, seed=seed)

        with ThreadPoolExecutor(8) as pool:
            answers = list(pool.map(one, [0, 1] * 4))
    finally:
        service.stop()
        runner.join(30)
        del engine._plan
    assert seen == {"model-thread"} and not runner.is_alive()
    local = [engine.plan(engine.plan_request(plan_body(study, seed=s))).model_dump(mode="json") for s in (0, 1)]
    for r, s in zip(answers, [0, 1] * 4):
        assert r["grasp"]["vertex"] == local[s]["grasp"]["vertex"]
        np.testing.assert_array_equal(r["waypoints"], local[s]["waypoints"])
