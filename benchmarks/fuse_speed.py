"""Fuse speed on one core: observations (render, sensor model, fusion, augmentation) per second.

Uses the perception states of `data/simulate/<garment>` when they exist, else simulates a few.
Run:  python benchmarks/fuse_speed.py [--params params.yaml] [--count 24]
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

from uniclothdiff.assets import build_template  # noqa: E402
from uniclothdiff.config import load_params  # noqa: E402
from uniclothdiff.data import read_perception_states  # noqa: E402
from uniclothdiff.perception.stage import FuseJob, State, run_fuse_job  # noqa: E402
from uniclothdiff.sim.episodes import simulate_item  # noqa: E402


def states_for(params, garment, template, count):
    sim_dir = Path("data/simulate") / garment
    if (sim_dir / "manifest.json").exists():
        states = [State(s.positions, s.rigid_geometry, "perception", s.index, -1, s.split)
                  for s in read_perception_states(sim_dir)]
        if len(states) >= count:
            return states[:count]
    items = [simulate_item(template, params.simulate, params.seed, garment, "perception", i) for i in range(count)]
    return [State(it.arrays["positions"], it.arrays["rigid_geometry"], "perception", it.index, -1, "train")
            for it in items if it.arrays is not None]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--count", type=int, default=24)
    args = ap.parse_args()
    params = load_params(args.params)
    a, fp = params.assets, params.fuse
    for g in params.garments:
        t = build_template(g, a.specs[g], a.n_patches, a.density_kg_m3, a.thickness_m, params.seed)
        states = states_for(params, g, t, args.count)
        run_fuse_job(FuseJob(np.asarray(t.faces), fp, params.seed, g, tuple(states[:1])))  # warm caches
        t0 = time.perf_counter()
        rows = run_fuse_job(FuseJob(np.asarray(t.faces), fp, params.seed, g, tuple(states)))
        wall = time.perf_counter() - t0
        ok = sum(r is not None for r, _ in rows)
        print(f"fuse {g} ({t.n_vertices} vertices, {fp.cameras} x {fp.camera} at scale {fp.image_scale}, "
              f"{fp.points} points): {ok / wall:.1f} observations per s per core ({ok} in {wall:.1f} s)")


if __name__ == "__main__":
    main()
