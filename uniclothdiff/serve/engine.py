"""The in-process estimator and planner over a loaded bundle: one code path for the HTTP service,
`uniclothdiff plan-once` and the deploy stage's check.

Estimate: the cloud is voxelised and resampled to the DPM's input size exactly as `uniclothdiff
ingest` does (fuse.voxel_m, fuse.points, no augmentation), estimated with the DPM (first sample, as
in the closed-loop trials), then fitted onto the cloud by scale + ICP (alignment.py). A cloud that the
grid collapses to a few voxels is still estimated (`points_used` says how many distinct points the DPM
saw): a count after the grid is not something the published schema can state, and the service refuses
nothing its schema accepts (contract.py).

Plan: the current state (a cloud's estimate or a given mesh), earlier observations if any (the
oldest repeated to fill the DDM's history, as the trials do at their start; each cloud's estimate
tracked from the state before it at dpm.track_steps, as the trials track theirs) and the goal go through
the CEM / MPPI planner with the DDM, at the bundle's plan params or the request's budget. A held
vertex is kept until its estimate is within plan.regrasp_m of its goal (the trials' rule).

Every random draw is seeded from the request's seed (fresh generators and a fresh LearnedDynamics
per request), and requests are served one at a time under a lock, so the same request gives the
same answer however many arrive together.

Where the model work runs: by default on the caller's thread. The service instead hands it to one
thread that runs `serve_forever` (the main thread, see server.Service): with torch's CPU threads
the same plan took about 1.7x longer when driven from a worker thread than from the main thread
(measured on the default study's 2-core machine).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import queue
import threading
import time
from concurrent.futures import Future

import numpy as np
import torch

from .. import seeds
from ..models.predictors import estimate as dpm_estimate
from ..perception.fusion import augment_points
from ..planning.informed import keeps_grasp
from ..planning.planner import Planner, planner_config
from ..models.rollouts import LearnedDynamics
from .alignment import AlignConfig, align_to_cloud
from .bundle import code_sha256
from .schema import (Alignment, EstimateRequest, EstimateResponse, Grasp, Limits, PlanBudget, PlanRequest,
                     PlanResponse, RequestError, Timing, Uncertainty, validate)


def _libc_trim():
    """glibc's malloc_trim, or None where the C library has none (musl, macOS)."""
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


MALLOC_TRIM = _libc_trim()


def release_free_memory() -> None:
    """Hand the C heap's free pages back to the OS. Requests allocate and free arrays of every size (clouds up
    to deploy.max_points, meshes, candidate batches); glibc keeps the freed memory, so a long-running service's
    RSS climbed in steps (the soak with the default study's bundle: +7.3% from minute 2 to 10 without this)."""
    if MALLOC_TRIM is not None:
        MALLOC_TRIM(0)


def spread_m(samples: np.ndarray) -> np.ndarray:
    """Per-vertex spread over the first axis: sqrt of the summed per-axis variance (m)."""
    return np.sqrt(np.asarray(samples, dtype=np.float64).var(axis=0).sum(axis=-1))


class Engine:
    """Estimates and plans over a loaded bundle; thread-safe (one request at a time)."""

    def __init__(self, bundle, threads: int | None = None):
        self.bundle = bundle
        self.limits = Limits.of(bundle)
        self.align_config = AlignConfig.from_params(bundle.deploy)
        # Whether this process runs the code the bundle was built with (the package source's hash).
        self.code_matches_bundle = bundle.manifest.get("code_sha256") == code_sha256()
        self._lock = threading.Lock()
        self._jobs: queue.Queue | None = None  # set while a thread runs serve_forever
        self._worker: threading.Thread | None = None
        if threads:
            torch.set_num_threads(threads)

    def serve_forever(self, stop: threading.Event, poll_s: float = 0.05) -> None:
        """Run every request's model work on the calling thread until stop is set; once the queue runs dry after
        work, the freed C heap goes back to the OS (release_free_memory: idle time, not a request's)."""
        jobs: queue.Queue = queue.Queue()
        self._jobs, self._worker = jobs, threading.current_thread()
        worked = False
        try:
            while not stop.is_set():
                try:
                    fn, req, since, future = jobs.get(timeout=0.0 if worked else poll_s)
                except queue.Empty:
                    if worked:
                        release_free_memory()
                    worked = False
                    continue
                worked = True
                if future.set_running_or_notify_cancel():
                    try:
                        future.set_result(self._locked(fn, req, since=since))
                    except Exception as err:  # handed to the waiting request (RequestError -> 4xx)
                        future.set_exception(err)
                    except BaseException:  # Ctrl+C: the request fails, the interrupt goes on
                        future.set_exception(RuntimeError("the engine stopped"))
                        raise
        finally:
            self._jobs = self._worker = None
            while not jobs.empty():
                jobs.get_nowait()[3].set_exception(RuntimeError("the engine stopped"))

    # ------------------------------------------------------------------ requests

    def estimate_request(self, obj) -> EstimateRequest:
        """A decoded body as a validated estimate request (RequestError otherwise)."""
        return validate(EstimateRequest, obj, self.limits)

    def plan_request(self, obj) -> PlanRequest:
        """A decoded body as a validated plan request (RequestError otherwise)."""
        return validate(PlanRequest, obj, self.limits)

    def health(self) -> dict:
        b = self.bundle
        return {"status": "ok", "bundle_id": b.bundle_id, "code_sha256": b.manifest.get("code_sha256"),
                "params_sha256": b.manifest["params_sha256"], "code_matches_bundle": self.code_matches_bundle,
                "device": "cpu", "threads": torch.get_num_threads(),
                "garments": {g: {"vertices": m.n_vertices, "history": m.history, "embodiment": m.embodiment}
                             for g, m in b.garments.items()},
                "limits": {"max_points": b.deploy.max_points, "min_points": b.deploy.min_points,
                           "max_body_bytes": b.deploy.max_body_bytes,
                           "workspace_min_m": list(b.deploy.workspace_min_m),
                           "workspace_max_m": list(b.deploy.workspace_max_m),
                           "max_iterations": b.deploy.max_iterations, "max_samples": b.deploy.max_samples,
                           "max_horizon": b.deploy.max_horizon, "max_history": b.deploy.max_history},
                "plan_defaults": {"method": b.plan.method, "iterations": b.plan.iterations,
                                  "samples": b.plan.samples, "horizon": b.plan.horizon}}

    # ------------------------------------------------------------------ estimate

    def _cloud_to_mesh(self, garment: str, points: np.ndarray, seed: int, index: int, align: bool, guess=None):
        """(vertices (V, 3), resampled cloud, distinct points, alignment info | None) of one cloud; guess, the
        state of the observation before it, tracks the estimate at the bundle's dpm.track_steps."""
        fp = self.bundle.fuse
        rng = np.random.default_rng(seeds.serving(seed, garment, "resample", index))
        pts, info = augment_points(rng, points, (0.0, 0.0), 0.0, fp.voxel_m, fp.points)
        vertices = dpm_estimate(self.bundle.garments[garment].dpm, pts, seeds.serving(seed, garment, "dpm", index),
                                guess, self.bundle.dpm.track_steps)
        vertices = np.asarray(vertices, dtype=np.float64)
        if not np.isfinite(vertices).all():
            raise RuntimeError(f"DPM of {garment} gave non-finite vertices")
        aligned = None
        if align:
            vertices, aligned = align_to_cloud(vertices, pts, self.align_config)
        return vertices, pts, info["n_unique"], aligned

    def _locked(self, fn, req, since: float | None = None):
        t0 = time.perf_counter() if since is None else since
        with self._lock:
            queued = time.perf_counter() - t0
            with torch.inference_mode():
                return fn(req, queued)

    def _run(self, fn, req):
        """fn(req) on the serving thread if one runs (waiting for it), else here; one request at a time."""
        jobs = self._jobs
        if jobs is None or threading.current_thread() is self._worker:
            return self._locked(fn, req)
        future: Future = Future()
        since = time.perf_counter()
        jobs.put((fn, req, since, future))
        while True:
            try:
                return future.result(timeout=1.0)
            except TimeoutError:
                if self._jobs is jobs:
                    continue
                try:  # the serving thread stopped: run it here unless it took it already
                    claimed = future.set_running_or_notify_cancel()
                except RuntimeError:
                    claimed = False
                if claimed:
                    return self._locked(fn, req, since=since)

    def estimate(self, req: EstimateRequest) -> EstimateResponse:
        """POST /v1/estimate."""
        return self._run(self._estimate, req)

    def _estimate(self, req: EstimateRequest, queued: float) -> EstimateResponse:
        t0 = time.perf_counter()
        g, seed = req.garment, self.bundle.seed if req.seed is None else req.seed
        vertices, pts, used, aligned = self._cloud_to_mesh(g, req.points, seed, 0, req.align)
        spread = None
        if req.uncertainty:
            k = self.bundle.deploy.uncertainty_samples
            gen = torch.Generator().manual_seed(seeds.serving(seed, g, "dpm_spread"))
            samples = self.bundle.garments[g].dpm.predict(torch.from_numpy(pts[None]), samples=k, generator=gen)
            spread = spread_m(samples[:, 0].numpy())
        dt = time.perf_counter() - t0
        return EstimateResponse(bundle_id=self.bundle.bundle_id, garment=g, seed=seed, vertices=vertices,
                                points_used=used, alignment=Alignment(**aligned) if aligned else None,
                                spread_m=spread, timing=Timing(queue_s=queued, estimate_s=dt, total_s=dt))

    # ------------------------------------------------------------------ plan

    def plan(self, req: PlanRequest) -> PlanResponse:
        """POST /v1/plan."""
        return self._run(self._plan, req)

    def _state(self, garment, state, seed, index, align, guess=None):
        if state.mesh is not None:
            return state.mesh, None
        vertices, _, _, aligned = self._cloud_to_mesh(garment, state.points, seed, index, align, guess)
        return vertices, aligned

    def _plan(self, req: PlanRequest, queued: float) -> PlanResponse:
        t0 = time.perf_counter()
        b, g = self.bundle, req.garment
        models, pp = b.garments[g], b.plan
        seed = b.seed if req.seed is None else req.seed
        earlier, guess = [], None  # oldest first, each observation's estimate tracked from the one before
        for k, s in enumerate(req.history):
            guess = self._state(g, s, seed, 2 + k, req.align, guess)[0]
            earlier.append(guess)
        current, aligned = self._state(g, req.observation, seed, 0, req.align, guess)
        goal, _ = self._state(g, req.goal, seed, 1, req.align)
        h = models.history
        frames = (earlier + [current])[-h:]
        history = np.stack([frames[0]] * (h - len(frames)) + frames)
        t1 = time.perf_counter()

        budget = {k: v for k, v in req.budget.model_dump().items() if v is not None}
        pp = pp.model_copy(update={**budget, "elites": min(pp.elites, budget.get("samples", pp.samples))})
        spread_weight = pp.uncertainty_weight if req.uncertainty_aware else 0.0
        config = planner_config(pp, b.simulate, spread_weight=spread_weight, floor_m=b.deploy.floor_m)
        dynamics = LearnedDynamics(models.ddm, pp.uncertainty_samples if req.uncertainty_aware else 1, b.ddm.commit,
                                   seeds.serving(seed, g, "ddm"), sample_steps=pp.sample_steps)
        held = req.held_vertex
        keep = keeps_grasp(held, current, goal, pp.regrasp_m)
        rng = np.random.default_rng(seeds.serving(seed, g, "planner"))
        plan = Planner(dynamics, config, models.n_vertices).plan(history, goal, rng, grasp=held if keep else None)
        if not (np.isfinite(plan.cost) and np.isfinite(plan.predicted).all()):
            raise RequestError(422, "the DDM's predictions diverged for every candidate: no finite plan for this "
                                    "observation and goal")

        uncertainty = None
        if req.uncertainty:
            k = b.deploy.uncertainty_samples
            sampler = LearnedDynamics(models.ddm, k, b.ddm.commit, seeds.serving(seed, g, "ddm_spread"),
                                      sample_steps=pp.sample_steps)
            grasps = np.full((1, len(plan.actions)), plan.grasp, dtype=np.int64)
            s = spread_m(sampler(history[None], grasps, plan.actions[None])[:, 0])
            uncertainty = Uncertainty(samples=k, spread_m=s, final_mean_spread_m=float(s[-1].mean()))
        t2 = time.perf_counter()

        start = current[plan.grasp]
        radius = models.ddm.hand_radius_m
        held_set = (np.flatnonzero(np.linalg.norm(current - start, axis=1) <= radius).tolist() if radius > 0
                    else [plan.grasp])
        return PlanResponse(
            bundle_id=b.bundle_id, garment=g, embodiment=req.embodiment or models.embodiment, seed=seed,
            grasp=Grasp(vertex=plan.grasp, position=start, vertices=held_set),
            waypoints=start + np.cumsum(plan.actions, axis=0), actions=plan.actions, cost=plan.cost,
            costs_per_iteration=[c if np.isfinite(c) else None for c in plan.costs_per_iteration],
            budget=PlanBudget(method=pp.method, iterations=pp.iterations, samples=pp.samples, horizon=pp.horizon),
            current=current, alignment=Alignment(**aligned) if aligned else None,
            predicted=plan.predicted if req.return_states else None, uncertainty=uncertainty,
            timing=Timing(queue_s=queued, estimate_s=t1 - t0, plan_s=t2 - t1, total_s=t2 - t0))
