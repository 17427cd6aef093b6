"""Simulation speed on one core: simulated seconds per wall second, and dynamics transitions per second.

Scene: a square cloth dropped onto the table, then folded corner to corner by the gripper
and released, self-collision on, at the default physics params. Run:
    python benchmarks/sim_speed.py [--params params.yaml]

With the optional `bench` extra installed (`pip install -e .[bench]`: MuJoCo), the same scene is
also run in MuJoCo flex with its self-collision on (benchmarks/mujoco_flex.py), in this process on
one thread, and the ratio of the two rates is printed; each side prints its own physics check
(distance of corner 0 to the goal at the release and at the end, lowest vertex, largest edge strain).
"""
from __future__ import annotations

import argparse
import os
import time

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

import mujoco_flex  # noqa: E402  (benchmarks/ is on sys.path when this file is run)

from uniclothdiff.assets import build_template  # noqa: E402
from uniclothdiff.config import SquareSpec, load_params  # noqa: E402
from uniclothdiff.sim.cloth import ClothSolver  # noqa: E402
from uniclothdiff.sim.episodes import simulate_item  # noqa: E402
from uniclothdiff.sim.scene import ClothScene, cloth_params  # noqa: E402


def drop_and_fold(template, sim, checks: dict | None = None) -> tuple[float, float]:
    """Run the drop-and-fold scene; returns (simulated seconds, wall seconds).

    checks, if given, receives the physics check: distance of corner 0 to the goal at the
    release and at the end (m), the lowest vertex z (m) and the largest |edge strain| at the end.
    """
    solver = ClothSolver(template.vertices, template.faces, template.edges, template.mass, cloth_params(sim))
    x = template.vertices.astype(np.float64).copy()
    x[:, 2] += 0.05 + 0.2 * x[:, 0]
    scene = ClothScene(solver, x)
    n = int(round(np.sqrt(template.n_vertices)))
    t0 = time.perf_counter()
    scene.settle(1.0)
    goal = scene.x[n * n - 1] + [0.0, 0.0, 0.016]
    scene.carry(0, goal, int(round(1.5 / sim.dt_s)))
    at_release = float(np.linalg.norm(scene.x[0] - goal))
    scene.settle(1.0)
    wall = time.perf_counter() - t0
    if checks is not None:
        checks.update(at_release_m=at_release, final_m=float(np.linalg.norm(scene.x[0] - goal)),
                      min_z=float(scene.x[:, 2].min()), max_strain=float(np.abs(solver.edge_strain(scene.x)).max()))
    return scene.time_s, wall


def print_check(name: str, c: dict) -> None:
    print(f"  {name} check: corner 0 to goal {100 * c['at_release_m']:.1f} cm at release, "
          f"{100 * c['final_m']:.1f} cm after settling; lowest vertex z {1000 * c['min_z']:.1f} mm; "
          f"largest |edge strain| {c['max_strain']:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--episodes", type=int, default=8)
    # Best of 5 on both sides: on this shared VM a run's rate moves by 5-10%, and best of 3 still drifts.
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mujoco-repeats", type=int, nargs=2, default=(5, 1), metavar=("N25", "N50"),
                    help="MuJoCo repeats at 25x25 and 50x50 (one 50x50 MuJoCo run takes minutes)")
    args = ap.parse_args()
    params = load_params(args.params)
    sim = params.simulate.model_copy(update={"self_collision": True})
    warm = build_template("warm", SquareSpec(kind="square", resolution=8, side_m=0.3), 4, 1e3, 1e-3, 0)
    drop_and_fold(warm, sim)  # compile the kernels outside the timing
    if not mujoco_flex.available():
        print("MuJoCo comparison skipped: mujoco is not installed (pip install -e .[bench])")
    for res, mj_repeats in zip((25, 50), args.mujoco_repeats):
        t = build_template(f"cloth{res}", SquareSpec(kind="square", resolution=res, side_m=0.3), 32,
                           params.assets.density_kg_m3, params.assets.thickness_m, 0)
        # Best of a few repeats: on a shared machine the slowest runs measure the neighbours.
        checks: dict = {}
        runs = [drop_and_fold(t, sim, checks) for _ in range(args.repeats)]
        rates = sorted(s / w for s, w in runs)
        print(f"drop-and-fold {res}x{res} ({t.n_vertices} vertices, self-collision on): "
              f"{rates[-1]:.2f} simulated s per wall s (best of {args.repeats}; median {rates[len(rates) // 2]:.2f}, "
              f"{runs[0][0]:.1f} simulated s per run)")
        print_check("ours", checks)
        if mujoco_flex.available():
            dt = mujoco_flex.timestep_s(sim, res)
            mj = [mujoco_flex.drop_and_fold(res, 0.3, float(t.mass.sum()), sim, dt, params.assets.thickness_m)
                  for _ in range(mj_repeats)]
            mj_rates = sorted(r["sim_s"] / r["wall_s"] for r in mj)
            print(f"  MuJoCo {mujoco_flex.version()} flex, same scene (timestep {dt:g} s, selfcollide auto): "
                  f"{mj_rates[-1]:.3f} simulated s per wall s (best of {mj_repeats}); "
                  f"ours / MuJoCo = {rates[-1] / mj_rates[-1]:.2f}")
            print_check("MuJoCo", mj[-1])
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
