"""Latency of one MPC replan with the trained DDM on this CPU: at the paper's planner (CEM, 5 iterations
x 16 samples, horizon 5, DDIM with the model's own step count), at the default study's planner, and
how it grows with the number of samples and the horizon.

Run after `dvc repro train_ddm` (models/ddm/<garment>-diffusion):
    python benchmarks/plan_speed.py [--params params.yaml] [--garment cloth] [--threads 2]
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
from uniclothdiff.models.saved import load_predictor
from uniclothdiff.planning.planner import Planner, PlannerConfig
from uniclothdiff.rollouts import LearnedDynamics


def replan_seconds(predictor, config: PlannerConfig, history, goal, sample_steps, repeats: int = 2) -> float:
    """Best-of wall time of one replan (after a warm-up)."""
    dyn = LearnedDynamics(predictor, 1, predictor.future, 0, sample_steps=sample_steps)
    planner = Planner(dyn, config, goal.shape[0])
    planner.plan(history, goal, np.random.default_rng(0))
    best = np.inf
    for k in range(repeats):
        t0 = time.perf_counter()
        planner.plan(history, goal, np.random.default_rng(k))
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--garment", default=None)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    params = load_params(args.params)
    g = args.garment or params.garments[0]
    template = load_template(Path("data/assets") / f"{g}.npz")
    model_dir = Path("models/ddm") / f"{g}-diffusion"
    if not (model_dir / "model.safetensors").exists():
        raise SystemExit(f"{model_dir} is not trained: run `dvc repro train_ddm@{g}-diffusion` first")
    ddm = load_predictor(model_dir, template)
    ep = next(read_episodes(Path("data/simulate") / g, split="test"))
    history, goal = ep.positions[:ddm.history], ep.positions[-1].astype(np.float64)
    pp = params.plan
    paper = PlannerConfig(iterations=5, samples=16, horizon=5, elites=4, action_max_m=params.simulate.action_max_m)
    default = PlannerConfig(pp.method, pp.iterations, pp.samples, pp.horizon, pp.init_std_m, elites=pp.elites,
                            action_max_m=params.simulate.action_max_m)
    print(f"{g}: DDM {sum(p.numel() for p in ddm.net.parameters()) / 1e6:.2f}M parameters, "
          f"{template.n_vertices} vertices, {args.threads} threads")
    t = replan_seconds(ddm, paper, history, goal, ddm.sample_steps)
    print(f"paper planner (5 it x 16 samples, horizon 5, DDIM-{ddm.sample_steps}): {t:.2f} s per replan "
          f"(target <= 2 s)")
    t = replan_seconds(ddm, paper, history, goal, 5)
    print(f"paper planner with DDIM-5 (model_speed: DDIM-5 held-out MSE within 10% of DDPM-full): {t:.2f} s "
          f"per replan")
    t = replan_seconds(ddm, default, history, goal, pp.sample_steps)
    print(f"default planner ({pp.iterations} it x {pp.samples} samples, horizon {pp.horizon}, "
          f"DDIM-{pp.sample_steps}): {t:.2f} s per replan")
    for n in (8, 16, 32):
        cfg = PlannerConfig(iterations=5, samples=n, horizon=5, elites=min(4, n), action_max_m=paper.action_max_m)
        print(f"  samples {n:>2}, horizon 5: {replan_seconds(ddm, cfg, history, goal, ddm.sample_steps):.2f} s")
    for h in (1, 5, 10):
        cfg = PlannerConfig(iterations=5, samples=16, horizon=h, elites=4, action_max_m=paper.action_max_m)
        print(f"  samples 16, horizon {h:>2}: {replan_seconds(ddm, cfg, history, goal, ddm.sample_steps):.2f} s")


if __name__ == "__main__":
    main()
