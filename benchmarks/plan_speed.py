"""Latency of one MPC replan with the trained DDM on this CPU: at the paper's planner (CEM, 5 iterations
x 16 samples, horizon 5, DDIM with the model's own step count), at the default study's planner, and
how it grows with the number of samples and the horizon. The paper's planner runs in one process with
the DDM's history encoded once per model call (DynamicsPredictor.cache_history, the default) and with
every frame run at every denoising step (the path before the cache, first on its own, then taking turns
with the new one), and the ratios are printed, of wall and of process CPU time (CPU time is the steadier
figure on a shared machine).

Run after `dvc repro train_ddm` (models/ddm/<garment>-diffusion):
    python benchmarks/plan_speed.py [--params params.yaml] [--garment cloth] [--threads 2] [--model DIR] [--repeats 3]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from uniclothdiff.assets import load_template
from uniclothdiff.config import load_params
from uniclothdiff.data.episodes import read_episodes
from uniclothdiff.train.saved import load_predictor
from uniclothdiff.planning.planner import TABLE_TOP_M, Planner, PlannerConfig, planner_config
from uniclothdiff.models.rollouts import LearnedDynamics


def timed_plan(planner: Planner, history, goal, seed: int) -> tuple[float, float]:
    """Wall time and process CPU time (all threads) of one replan."""
    t0, c0 = time.perf_counter(), time.process_time()
    planner.plan(history, goal, np.random.default_rng(seed))
    return time.perf_counter() - t0, time.process_time() - c0


def replan_seconds(predictor, config: PlannerConfig, history, goal, sample_steps, repeats: int = 2) -> float:
    """Best-of wall time of one replan (after a warm-up)."""
    dyn = LearnedDynamics(predictor, 1, predictor.future, 0, sample_steps=sample_steps)
    planner = Planner(dyn, config, goal.shape[0])
    planner.plan(history, goal, np.random.default_rng(0))
    return min(timed_plan(planner, history, goal, k)[0] for k in range(repeats))


def cache_seconds(predictor, config: PlannerConfig, history, goal, sample_steps, repeats: int = 3) -> dict:
    """Median (wall, CPU) replan times of three paths, each after a warm-up:
    "before": every frame at every step through the training path (cache_history = False), timed first,
    while the process still has the default allocator (as before the cache);
    "after": the history encoded once per call (the default; it also makes the process keep freed
    memory, models.predictors.keep_freed_memory), taking turns with
    "old_kept": the old path again, now with the freed-memory setting, so that the network's part of
    the change is seen alone and a change in the machine's load reaches both."""
    planner = Planner(LearnedDynamics(predictor, 1, predictor.future, 0, sample_steps=sample_steps), config,
                      goal.shape[0])
    times = {"before": [], "after": [], "old_kept": []}
    predictor.cache_history = False
    for k in range(-1, repeats):  # k = -1: warm-up
        t = timed_plan(planner, history, goal, max(k, 0))
        if k >= 0:
            times["before"].append(t)
    for k in range(-1, repeats):
        for name, cached in (("after", True), ("old_kept", False)):
            predictor.cache_history = cached
            t = timed_plan(planner, history, goal, max(k, 0))
            if k >= 0:
                times[name].append(t)
    predictor.cache_history = True
    return {name: tuple(np.median(np.array(ts), axis=0)) for name, ts in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--garment", default=None)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--model", default=None, help="a trained DDM's folder (default: models/ddm/<garment>-diffusion)")
    ap.add_argument("--data", default="data", help="the folder holding assets/ and simulate/")
    ap.add_argument("--paper-only", action="store_true", help="time the paper planner only (no sweeps)")
    ap.add_argument("--repeats", type=int, default=3, help="timed replans of each path (after a warm-up)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    params = load_params(args.params)
    g = args.garment or params.garments[0]
    template = load_template(Path(args.data) / "assets" / f"{g}.npz")
    model_dir = Path(args.model or Path("models/ddm") / f"{g}-diffusion")
    if not (model_dir / "model.safetensors").exists():
        raise SystemExit(f"{model_dir} is not trained: run `dvc repro train_ddm@{g}-diffusion` first")
    ddm = load_predictor(model_dir, template)
    ep = next(read_episodes(Path(args.data) / "simulate" / g, split="test"))
    history, goal = ep.positions[:ddm.history], ep.positions[-1].astype(np.float64)
    pp = params.plan
    def planner(**sizes) -> PlannerConfig:  # the params' planner with other sizes (the paper's: 5 x 16, horizon 5)
        return planner_config(pp.model_copy(update=sizes), params.simulate, spread_weight=0.0, floor_m=TABLE_TOP_M)

    paper = planner(iterations=5, samples=16, horizon=5, elites=4)
    default = planner()
    print(f"{g}: DDM {sum(p.numel() for p in ddm.net.parameters()) / 1e6:.2f}M parameters, "
          f"{template.n_vertices} vertices, {args.threads} threads")
    m = cache_seconds(ddm, paper, history, goal, ddm.objective.sample_steps, args.repeats)
    (t, cpu), (before, before_cpu), (kept, kept_cpu) = m["after"], m["before"], m["old_kept"]
    print(f"paper planner (5 it x 16 samples, horizon 5, DDIM-{ddm.objective.sample_steps}), median of {args.repeats}: "
          f"{t:.2f} s per replan (target <= 2 s; CPU {cpu:.2f} s); before (every frame at every step, default "
          f"allocator) {before:.2f} s (CPU {before_cpu:.2f} s): {before / t:.2f}x wall, {before_cpu / cpu:.2f}x "
          f"CPU; the old path taking turns with the new, both keeping freed memory: {kept:.2f} s (CPU "
          f"{kept_cpu:.2f} s): {kept / t:.2f}x wall, {kept_cpu / cpu:.2f}x CPU")
    if args.paper_only:
        return
    t = replan_seconds(ddm, paper, history, goal, 5)
    print(f"paper planner with DDIM-5 (model_speed: DDIM-5 held-out MSE within 10% of DDPM-full): {t:.2f} s "
          f"per replan")
    t = replan_seconds(ddm, default, history, goal, pp.sample_steps)
    print(f"default planner ({pp.iterations} it x {pp.samples} samples, horizon {pp.horizon}, "
          f"DDIM-{pp.sample_steps}): {t:.2f} s per replan")
    for n in (8, 16, 32):
        cfg = planner(iterations=5, samples=n, horizon=5, elites=min(4, n))
        print(f"  samples {n:>2}, horizon 5: {replan_seconds(ddm, cfg, history, goal, ddm.objective.sample_steps):.2f} s")
    for h in (1, 5, 10):
        cfg = planner(iterations=5, samples=16, horizon=h, elites=4)
        print(f"  samples 16, horizon {h:>2}: {replan_seconds(ddm, cfg, history, goal, ddm.objective.sample_steps):.2f} s")


if __name__ == "__main__":
    main()
