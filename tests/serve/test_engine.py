"""The engine: per-request seeds, history, the uncertainty-aware planner, and one code path for every caller."""
import numpy as np

from uniclothdiff.serve.wire import NPZ, JSON, decode_body, encode_json, encode_npz


def _plan(engine, body):
    return engine.plan(engine.plan_request(body))


def test_the_same_request_gives_the_same_plan_and_another_seed_another(engine, study):
    body = {"garment": "cloth", "observation": {"points": study.cloud}, "goal": {"mesh": study.goal}}
    a, b, c = _plan(engine, body), _plan(engine, body), _plan(engine, {**body, "seed": 7})
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert a.seed == engine.bundle.seed and c.seed == 7
    assert not np.array_equal(a.actions, c.actions)


def test_json_and_npz_bodies_validate_to_the_same_request(engine, study):
    body = {"garment": "cloth", "observation": {"points": study.cloud}, "history": [{"mesh": study.now}],
            "goal": {"mesh": study.goal}, "budget": {"samples": 4}, "seed": 2}
    limit = engine.bundle.deploy.max_body_bytes
    via_json = engine.plan_request(decode_body(encode_json(body), JSON, limit))
    via_npz = engine.plan_request(decode_body(encode_npz(body), NPZ, limit))
    np.testing.assert_array_equal(via_json.observation.points, via_npz.observation.points)
    np.testing.assert_array_equal(via_json.history[0].mesh, via_npz.history[0].mesh)
    assert via_json.budget == via_npz.budget and via_json.seed == via_npz.seed == 2
    np.testing.assert_array_equal(engine.plan(via_json).waypoints, engine.plan(via_npz).waypoints)


def test_only_the_last_history_frames_count_and_uncertainty_aware_planning_runs(engine, study):
    h = engine.bundle.garments["cloth"].history
    body = {"garment": "cloth", "observation": {"mesh": study.now}, "goal": {"mesh": study.goal}}
    older = [{"mesh": study.goal}] * 3  # beyond the DDM's history: ignored
    recent = [{"mesh": study.now}] * (h - 1)
    a = _plan(engine, {**body, "history": recent})
    b = _plan(engine, {**body, "history": older + recent})
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    aware = _plan(engine, {**body, "uncertainty_aware": True, "uncertainty": True})
    assert np.isfinite(aware.cost) and aware.uncertainty.spread_m.shape == (len(aware.actions), 64)


def test_the_serving_thread_hands_freed_memory_back_once_the_queue_runs_dry(engine, study, monkeypatch):
    import threading
    import time

    import uniclothdiff.serve.engine as E

    trims = []
    monkeypatch.setattr(E, "MALLOC_TRIM", lambda pad: trims.append(pad))
    stop = threading.Event()
    worker = threading.Thread(target=engine.serve_forever, args=(stop,), kwargs={"poll_s": 0.01})
    worker.start()
    try:
        while engine._jobs is None:
            time.sleep(0.01)
        assert trims == []  # idle from the start: nothing freed, nothing to hand back
        body = {"garment": "cloth", "points": study.cloud}
        engine.estimate(engine.estimate_request(body))
        engine.estimate(engine.estimate_request(body))
        deadline = time.time() + 5
        while len(trims) < 2 and time.time() < deadline:
            time.sleep(0.01)
        assert trims == [0, 0]  # after each request, once the queue ran dry; never while idle
    finally:
        stop.set()
        worker.join()


def test_a_history_of_clouds_is_tracked_oldest_first_at_the_bundles_track_steps(engine, study, monkeypatch):
    """Each cloud of the history is estimated from the state before it (a mesh state is its own guess), the
    current observation from the last of them, the goal alone; all at the bundle's dpm.track_steps."""
    import uniclothdiff.serve.engine as E

    k = engine.bundle.dpm.track_steps
    assert k >= 2  # the tiny bundle tracks (tests/helpers.py)
    calls, real = [], E.dpm_estimate

    def spy(dpm, pts, seed, guess=None, track_steps=0):
        out = real(dpm, pts, seed, guess, track_steps)
        calls.append((pts.mean(0), None if guess is None else np.asarray(guess).copy(), track_steps, out))
        return out

    monkeypatch.setattr(E, "dpm_estimate", spy)
    shift = np.array([0.01, 0.0, 0.0])
    older, newer = np.asarray(study.cloud) - shift, np.asarray(study.cloud) + shift
    body = {"garment": "cloth", "observation": {"points": study.cloud}, "goal": {"points": study.cloud},
            "history": [{"points": older}, {"mesh": study.now}, {"points": newer}], "align": False}
    _plan(engine, body)
    (c0, g0, k0, _), (c1, g1, k1, e1), (_, g2, k2, _), (_, g3, k3, _) = calls  # history, current, goal
    assert c0[0] < c1[0]  # the oldest cloud first
    assert g0 is None and {k0, k1, k2, k3} == {k}
    np.testing.assert_array_equal(g1, study.now)  # the mesh before it
    np.testing.assert_allclose(g2, e1)  # the current observation tracks the last history estimate
    assert g3 is None  # the goal is no frame of the sequence
