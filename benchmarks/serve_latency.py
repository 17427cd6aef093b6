"""Latency of POST /v1/plan on the real bundle at the default settings: p50 / p95 over N requests.

The service runs in this process on a free loopback port, arranged as `uniclothdiff serve` runs it
(server.Service: HTTP in a thread, model work on the main thread). Each request is the deploy stage's
held-out check request (a fused cloud of the garment as the observation, a held-out ground-truth mesh
as the goal, the bundle's default planner budget), sent one after another through the Python client,
each with its own seed. Run after `dvc repro deploy`:

    python benchmarks/serve_latency.py [--bundle models/bundle] [--garment cloth] [--requests 20] [--threads 2]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from uniclothdiff.serve.app import create_app
from uniclothdiff.serve.bundle import load_bundle
from uniclothdiff.serve.client import Client
from uniclothdiff.serve.engine import Engine
from uniclothdiff.serve.server import Service
from uniclothdiff.serve.stage import check_paths, read_state_file


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bundle", default="models/bundle")
    ap.add_argument("--garment", default=None, help="default: every garment of the bundle")
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = ap.parse_args()
    if not (Path(args.bundle) / "manifest.json").exists():
        raise SystemExit(f"{args.bundle} is not built: run `dvc repro deploy` first")
    engine = Engine(load_bundle(args.bundle), args.threads)
    b = engine.bundle
    print(f"bundle {b.bundle_id}: planner {b.plan.method} {b.plan.iterations} it x {b.plan.samples} samples, "
          f"horizon {b.plan.horizon}, DDIM-{b.plan.sample_steps}; {args.threads} torch threads")
    service = Service(engine, create_app(engine), port=0, log_level="warning")
    garments = [args.garment] if args.garment else list(b.garments)

    def measure(url: str) -> None:
        try:
            with Client(url) as client:
                for g in garments:
                    paths = check_paths(b.path, g)
                    obs, goal = read_state_file(paths["observation"]), read_state_file(paths["goal"])
                    client.plan(g, obs, goal, seed=10_000)  # warm-up
                    wall, server = [], []
                    for k in range(args.requests):
                        t0 = time.perf_counter()
                        r = client.plan(g, obs, goal, seed=k)
                        wall.append(time.perf_counter() - t0)
                        server.append(r["timing"])
                    w = np.array(wall)
                    est, plan = (np.median([t[key] for t in server]) for key in ("estimate_s", "plan_s"))
                    print(f"{g}: /v1/plan over {args.requests} requests: p50 {np.percentile(w, 50):.3f} s, "
                          f"p95 {np.percentile(w, 95):.3f} s, max {w.max():.3f} s (median inside the engine: "
                          f"estimate {est:.3f} s + plan {plan:.3f} s; {len(obs['points'])} points in)")
        finally:
            service.stop()

    service.run(on_ready=measure)


if __name__ == "__main__":
    main()
