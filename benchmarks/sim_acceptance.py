"""Acceptance of simulated items at a params file's resolutions: first attempts kept, items given up, crossings.

Simulates N dynamics episodes and N perception states of every garment of the params (the
paper's 50x50 cloth, T-shirt and long-sleeve at resolution 25 with params/paper.yaml), exactly
as the simulate stage does (seeded items, rejection and redraw), and checks every saved frame
for self-intersection (edge-triangle crossings) and stretch. Run:
    python benchmarks/sim_acceptance.py --params params/paper.yaml --items 20 [--workers 2]
"""
from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

from uniclothdiff.assets import build_template  # noqa: E402
from uniclothdiff.config import load_params  # noqa: E402
from uniclothdiff.sim.episodes import simulate_item  # noqa: E402
from uniclothdiff.sim.intersection import crossings_per_frame  # noqa: E402


def run_item(args):
    """Simulate one item; returns its acceptance, crossing and strain figures and wall time."""
    params_path, garment, kind, index = args
    params = load_params(params_path)
    a = params.assets
    t = build_template(garment, a.specs[garment], a.n_patches, a.density_kg_m3, a.thickness_m, params.seed)
    t0 = time.perf_counter()
    item = simulate_item(t, params.simulate, params.seed, garment, kind, index)
    wall = time.perf_counter() - t0
    out = {"garment": garment, "kind": kind, "index": index, "attempt": item.attempt, "given_up": item.arrays is None,
           "reasons": [r["reason"] for r in item.rejected], "wall_s": wall, "vertices": t.n_vertices,
           "time_steps": item.time_steps, "steps_halved": item.steps_halved}
    if item.arrays is not None:
        frames = item.arrays["positions"]
        frames = frames if frames.ndim == 3 else frames[None]
        cross = crossings_per_frame(frames.astype(np.float64), t.faces, t.edges)
        length = np.linalg.norm(frames[:, t.edges[:, 0]] - frames[:, t.edges[:, 1]], axis=2)
        rest = np.linalg.norm(t.vertices[t.edges[:, 0]] - t.vertices[t.edges[:, 1]], axis=1)
        out.update(frames=len(frames), crossing_frames=int((cross > 0).sum()),
                   max_strain=float((length / rest - 1).max()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params/paper.yaml")
    ap.add_argument("--items", type=int, default=20, help="episodes and perception states per garment")
    ap.add_argument("--first", type=int, default=0, help="index of the first item (to run a long check in parts)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--garments", nargs="+", help="a subset of the params' garments (default: all of them)")
    args = ap.parse_args()
    params = load_params(args.params)
    garments = args.garments or params.garments
    unknown = sorted(set(garments) - set(params.garments))
    if unknown:
        raise SystemExit(f"--garments: {', '.join(unknown)} not among the params' garments {params.garments}")
    jobs = [(args.params, g, kind, i) for g in garments for kind in ("episode", "perception")
            for i in range(args.first, args.first + args.items)]
    t0 = time.perf_counter()
    results = []
    with ProcessPoolExecutor(args.workers) as pool:
        for r in pool.map(run_item, jobs):  # one line per item as it comes, so a partial run still tells
            results.append(r)
            print(f"  {r['garment']} {r['kind']} {r['index']}: attempt {r['attempt']}, given up {r['given_up']}, "
                  f"crossing frames {r.get('crossing_frames')}, strain {r.get('max_strain', float('nan')):.3f}, "
                  f"{r['steps_halved']} of {r['time_steps']} time steps halved, {r['wall_s']:.1f} s", flush=True)
    print(f"{len(jobs)} items in {time.perf_counter() - t0:.0f} s on {args.workers} worker(s)")
    for g in garments:
        for kind in ("episode", "perception"):
            rs = [r for r in results if r["garment"] == g and r["kind"] == kind]
            kept = [r for r in rs if not r["given_up"]]
            first = sum(r["attempt"] == 0 and not r["given_up"] for r in rs)
            reasons = Counter(reason.split(": ", 1)[-1].split(" (")[0] for r in rs for reason in r["reasons"])
            print(f"{g} ({rs[0]['vertices']} vertices) {kind}: {first}/{len(rs)} first attempts accepted, "
                  f"{len(rs) - len(kept)} given up, {sum(len(r['reasons']) for r in rs)} rejected attempts "
                  f"{dict(reasons)}; "
                  f"crossing frames {sum(r['crossing_frames'] for r in kept)} of {sum(r['frames'] for r in kept)}; "
                  f"largest saved edge strain {max((r['max_strain'] for r in kept), default=float('nan')):.3f}; "
                  f"{sum(r['steps_halved'] for r in kept)} of {sum(r['time_steps'] for r in kept)} time steps halved; "
                  f"{np.mean([r['wall_s'] for r in rs]):.1f} s per item")


if __name__ == "__main__":
    main()
