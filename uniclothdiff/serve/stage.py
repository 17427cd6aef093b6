"""The deploy stage: build the bundle, then prove that a fresh process plans exactly as this one does.

1. build models/bundle.partial (bundle.py): DPM + DDM + template of every garment, params, manifest;
2. load it here and plan, for every garment, from a held-out observation (the first test-split cloud
   of data/fuse/<garment>) towards the ground truth of the next held-out state; store that request
   and plan in the bundle (check/), so a robot host can repeat the check (`uniclothdiff serve
   --self-check`), and rewrite the manifest;
3. run `uniclothdiff plan-once` on the stored request in a fresh Python process against the
   finished folder, and compare: the same grasp vertex and waypoints within 1e-6 m;
4. only then rename the folder to models/bundle, and write the metrics (reports/deploy.json).

The bundle and the metrics hold no commit, host or clock reading, so a rerun from the same inputs gives
the same bytes; the stage's wall times and plan latencies are returned apart, for reports/timings/.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..data.npz import write_json, write_npz
from ..data.publish import publishing
from .bundle import bundle_size, build_bundle, load_bundle, write_manifest
from .engine import Engine

CHECK_ATOL_M = 1e-6


class DeployCheckError(ValueError):
    """The bundle does not reproduce its plan (message is one line)."""


def held_out_pair(fuse_dir: Path, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """(cloud (P, 3), goal mesh (V, 3)): the first two held-out observations (with ground truth) inside the
    workspace box [lo, hi]: the first one's cloud and the second one's ground truth."""
    from ..data import read_observations

    inside = lambda x: bool(((x >= lo) & (x <= hi)).all())  # noqa: E731
    obs = [o for o in read_observations(fuse_dir, split="test")
           if o.positions is not None and inside(o.points) and inside(o.positions)]
    if len(obs) < 2:
        raise DeployCheckError(f"{fuse_dir}: fewer than two held-out observations with ground truth inside the "
                               f"workspace box deploy.workspace_min_m/max_m for the check")
    return np.asarray(obs[0].points, dtype=np.float32), np.asarray(obs[1].positions, dtype=np.float64)


def check_paths(bundle_dir: Path, garment: str) -> dict[str, Path]:
    c = Path(bundle_dir) / "check"
    return {"observation": c / f"{garment}-observation.npz", "goal": c / f"{garment}-goal.npz",
            "plan": c / f"{garment}-plan.json"}


def read_state_file(path: Path) -> dict:
    """A state from a file: an NPZ with `mesh` (V, 3) is a mesh; otherwise a capture (PLY / PCD / NPZ `points`)."""
    from ..perception.ingest import read_capture

    path = Path(path)
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                if "mesh" in z.files:
                    return {"mesh": np.asarray(z["mesh"], dtype=np.float64)}
        except Exception as err:  # zip or header errors: a malformed file
            raise ValueError(f"{path}: not a readable .npz ({type(err).__name__})") from None
    return {"points": read_capture(path).astype(np.float32)}


def plan_request(garment: str, observation: dict, goal: dict, **options) -> dict:
    """The wire form of a plan request (options: any other PlanRequest field)."""
    return {"garment": garment, "observation": observation, "goal": goal,
            **{k: v for k, v in options.items() if v is not None}}


def expected_plan(response: dict) -> dict:
    """What a reproduction must match: grasp, waypoints, cost (timing excluded)."""
    return {"grasp_vertex": response["grasp"]["vertex"], "waypoints": response["waypoints"],
            "cost": response["cost"], "seed": response["seed"]}


def compare_plans(garment: str, want: dict, got: dict, atol: float) -> float:
    """Largest waypoint difference (m) of got against want; DeployCheckError if the plans differ."""
    if got["grasp"]["vertex"] != want["grasp_vertex"]:
        raise DeployCheckError(f"deploy check {garment}: grasp vertex {got['grasp']['vertex']}, expected "
                               f"{want['grasp_vertex']}")
    a, b = np.asarray(got["waypoints"], dtype=np.float64), np.asarray(want["waypoints"], dtype=np.float64)
    if a.shape != b.shape:
        raise DeployCheckError(f"deploy check {garment}: waypoints of shape {a.shape}, expected {b.shape}")
    diff = float(np.abs(a - b).max()) if a.size else 0.0
    if not diff <= atol:
        raise DeployCheckError(f"deploy check {garment}: waypoints differ by up to {diff:.3g} m (allowed {atol:g} m)")
    return diff


def fresh_process_plan(bundle_dir: Path, garment: str, threads: int = 1,
                       timeout_s: float = 600.0) -> tuple[dict, float]:
    """`uniclothdiff plan-once` on the bundle's check request in a new interpreter: (response, wall seconds)."""
    paths = check_paths(bundle_dir, garment)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plan.json"
        cmd = [sys.executable, "-m", "uniclothdiff.cli", "plan-once", str(paths["observation"]), "--goal",
               str(paths["goal"]), "--garment", garment, "--bundle", str(bundle_dir), "--threads", str(threads),
               "--out", str(out)]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            last = (r.stderr.strip().splitlines() or [f"exit code {r.returncode}"])[-1]
            raise DeployCheckError(f"deploy check {garment}: the fresh process failed: {last}")
        return json.loads(out.read_text()), wall


def self_check(engine: Engine, atol: float = 1e-4) -> dict[str, float]:
    """Repeat the deploy stage's check requests of a loaded bundle here; the largest waypoint difference per garment."""
    out = {}
    for g in engine.bundle.garments:
        paths = check_paths(engine.bundle.path, g)
        if not paths["plan"].is_file():
            raise DeployCheckError(f"{paths['plan']}: missing (the bundle has no check request for {g})")
        req = plan_request(g, read_state_file(paths["observation"]), read_state_file(paths["goal"]))
        got = engine.plan(engine.plan_request(req)).model_dump(mode="json")
        out[g] = compare_plans(g, json.loads(paths["plan"].read_text()), got, atol)
    return out


def deploy(params, models_dir: Path, assets_dir: Path, fuse_dir: Path, out: Path, metrics_path: Path,
           threads: int = 1, provenance_path: Path | None = None) -> tuple[dict, dict]:
    """Build, check and publish the bundle: (the metrics written to metrics_path with the ids, the timings
    per garment). The metrics are numbers only; the bundle id and the code and params hashes go to
    provenance_path (a git-tracked record, so that `git log -S BUNDLE_ID` finds the commit of a bundle)."""
    # Published (renamed to out) only once a fresh process has reproduced every plan.
    with publishing(out) as tmp:
        manifest = build_bundle(params, models_dir, assets_dir, tmp)
        engine = Engine(load_bundle(tmp), threads)
        (tmp / "check").mkdir()
        expected, report, timings = {}, {}, {}
        for g in params.garments:
            points, goal = held_out_pair(Path(fuse_dir) / g, np.asarray(params.deploy.workspace_min_m),
                                         np.asarray(params.deploy.workspace_max_m))
            paths = check_paths(tmp, g)
            write_npz(paths["observation"], {"points": points})
            write_npz(paths["goal"], {"mesh": goal})
            response = engine.plan(engine.plan_request(plan_request(g, {"points": points}, {"mesh": goal})))
            expected[g] = expected_plan(response.model_dump(mode="json"))
            write_json(paths["plan"], expected[g])
            report[g] = {"grasp_vertex": expected[g]["grasp_vertex"]}
            timings[g] = {"plan_s": response.timing.total_s, "estimate_s": response.timing.estimate_s}
        info = {k: manifest[k] for k in ("garments", "sources", "code_sha256")}
        info["check"] = {g: {k: str(p.relative_to(tmp)) for k, p in check_paths(tmp, g).items()}
                         for g in params.garments}
        manifest = write_manifest(tmp, info)
        for g in params.garments:
            got, wall = fresh_process_plan(tmp, g, threads)
            report[g]["max_waypoint_difference_m"] = compare_plans(g, expected[g], got, CHECK_ATOL_M)
            timings[g]["fresh_process_s"] = wall
    files, size = bundle_size(manifest)
    # The DVC metric holds numbers only (`dvc metrics diff` compares them); the ids go to the provenance file.
    metrics = {"files": files, "bytes": size, "check_passed": True, "garments": report}
    ids = {k: manifest[k] for k in ("bundle_id", "code_sha256", "params_sha256")}
    Path(metrics_path).parent.mkdir(parents=True, exist_ok=True)
    write_json(metrics_path, metrics)
    if provenance_path is not None:
        write_json(provenance_path, ids)
    return {**metrics, **ids}, timings


def summary(m: dict, timings: dict, out: Path) -> str:
    """The deploy stage's one-line report of deploy's result."""
    checks = ", ".join(f"{g} grasp {r['grasp_vertex']} (plan {timings[g]['plan_s']:.2f} s)"
                       for g, r in m["garments"].items())
    return (f"deploy: bundle {m['bundle_id']} ({m['files']} files, {m['bytes'] / 1e6:.1f} MB) -> {out}; "
            f"a fresh process reproduced every plan ({checks})")
