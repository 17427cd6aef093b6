"""Simulation speed on one core: simulated seconds per wall second, and dynamics transitions per second.

Scene: a square cloth dropped onto the table, then folded corner to corner by the gripper
and released, self-collision on, at the default physics params. Run:
    python benchmarks/sim_speed.py [--params params.yaml]
"""
from __future__ import annotations

import argparse
import os
import time

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

from uniclothdiff.assets import build_template  # noqa: E402
from uniclothdiff.config import SquareSpec, load_params  # noqa: E402
from uniclothdiff.sim.cloth import ClothSolver  # noqa: E402
from uniclothdiff.sim.episodes import simulate_item  # noqa: E402
from uniclothdiff.sim.scene import ClothScene, cloth_params  # noqa: E402


def drop_and_fold(template, sim) -> tuple[float, float]:
    """Run the drop-and-fold scene; returns (simulated seconds, wall seconds)."""
    solver = ClothSolver(template.vertices, template.faces, template.edges, template.mass, cloth_params(sim))
    x = template.vertices.astype(np.float64).copy()
    x[:, 2] += 0.05 + 0.2 * x[:, 0]
    scene = ClothScene(solver, x)
    n = int(round(np.sqrt(template.n_vertices)))
    t0 = time.perf_counter()
    scene.settle(1.0)
    scene.carry(0, scene.x[n * n - 1] + [0.0, 0.0, 0.016], int(round(1.5 / sim.dt_s)))
    scene.settle(1.0)
    return scene.time_s, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    params = load_params(args.params)
    sim = params.simulate.model_copy(update={"self_collision": True})
    warm = build_template("warm", SquareSpec(kind="square", resolution=8, side_m=0.3), 4, 1e3, 1e-3, 0)
    drop_and_fold(warm, sim)  # compile the kernels outside the timing
    for res in (25, 50):
        t = build_template(f"cloth{res}", SquareSpec(kind="square", resolution=res, side_m=0.3), 32,
                           params.assets.density_kg_m3, params.assets.thickness_m, 0)
        # Best of a few repeats: on a shared machine the slowest runs measure the neighbours.
        runs = [drop_and_fold(t, sim) for _ in range(args.repeats)]
        rates = sorted(s / w for s, w in runs)
        print(f"drop-and-fold {res}x{res} ({t.n_vertices} vertices, self-collision on): "
              f"{rates[-1]:.2f} simulated s per wall s (best of {args.repeats}; median {rates[len(rates) // 2]:.2f}, "
              f"{runs[0][0]:.1f} simulated s per run)")
    g = params.garments[0]
    a = params.assets
    t = build_template(g, a.specs[g], a.n_patches, a.density_kg_m3, a.thickness_m, params.seed)
    t0 = time.perf_counter()
    steps = 0
    for i in range(args.episodes):
        item = simulate_item(t, params.simulate, params.seed, g, "episode", i)
        steps += 0 if item.arrays is None else len(item.arrays["actions"])
    wall = time.perf_counter() - t0
    print(f"dynamics episodes ({g}, default params, {args.episodes} episodes): "
          f"{steps / wall:.1f} transitions per s per core ({steps} transitions in {wall:.1f} s)")


if __name__ == "__main__":
    main()
