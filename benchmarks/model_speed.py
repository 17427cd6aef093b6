"""Model speed on this CPU: training samples/s, achieved FLOP/s against a measured matmul peak (MFU),
and DDPM-full vs DDIM-5/10/20 sampling time and held-out MSE of a trained DDM.

Run after `dvc repro train_ddm` (for the sampling part):
    python benchmarks/model_speed.py [--params params.yaml] [--garment cloth] [--presets cpu,small]

--presets measures training throughput and MFU at other network sizes too (MFU grows with the
width of the matmuls; the default `cpu` preset is too narrow to keep this CPU busy).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from uniclothdiff.assets import load_template
from uniclothdiff.config import load_params
from uniclothdiff.registry import KINDS, kind_module
from uniclothdiff.train.fitting import vertex_mse_m2
from uniclothdiff.train.saved import load_predictor, make_net, make_predictor, model_config


def matmul_peak_flops(n: int = 1024, repeats: int = 20) -> float:
    """Best sustained fp32 FLOP/s of a square matmul (the denominator of MFU)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(3):
        a @ b
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = max(best, 2 * n**3 / (time.perf_counter() - t0))
    return best


def training_step_rate(predictor, net, batch, steps: int = 10):
    """(samples/s, FLOP/s) of forward+backward+AdamW on one batch."""
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    with FlopCounterMode(display=False) as counter:
        predictor.loss(net, batch, g).backward()
    flops = counter.get_total_flops()
    opt.zero_grad()
    for _ in range(2):
        predictor.loss(net, batch, g).backward()
        opt.step()
        opt.zero_grad()
    t0 = time.perf_counter()
    for _ in range(steps):
        predictor.loss(net, batch, g).backward()
        opt.step()
        opt.zero_grad()
    dt = (time.perf_counter() - t0) / steps
    n = len(next(iter(batch.values())))
    return n / dt, flops / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--garment", default=None)
    ap.add_argument("--windows", type=int, default=8, help="held-out DDM windows for the sampling comparison")
    ap.add_argument("--presets", default=None, help="comma-separated network presets to time (default: the params')")
    args = ap.parse_args()
    params = load_params(args.params)
    g = args.garment or params.garments[0]
    template = load_template(Path("data/assets") / f"{g}.npz")
    peak = matmul_peak_flops()
    print(f"matmul peak ({torch.get_num_threads()} threads, fp32): {peak / 1e9:.1f} GFLOP/s")
    for kind in ("dpm", "ddm"):
        mp = getattr(params, kind)
        data = Path(f"data/{KINDS[kind].input_stage}") / g
        ds = kind_module(kind).training_data(params, data, template, 0.0)[0]
        batch = torch.utils.data.default_collate([ds[i % len(ds)] for i in range(mp.batch_size)])
        presets = args.presets.split(",") if args.presets else [mp.net.preset]
        for preset in presets:
            config = model_config(params, kind, g, "diffusion", template, 0.0)
            if args.presets:
                config["net"] = {**config["net"], "preset": preset, "overrides": {}}
            net = make_net(kind, config["net"], template, ds.stats, 0)
            pred = make_predictor(net, ds.stats, config)
            rate, flops = training_step_rate(pred, net, batch)
            print(f"train {kind} ({preset}, {sum(p.numel() for p in net.parameters()) / 1e6:.2f}M parameters, "
                  f"batch {mp.batch_size}): {rate:.1f} samples/s, {flops / 1e9:.2f} GFLOP/s achieved, "
                  f"MFU {flops / peak:.1%}")

    model_dir = Path("models/ddm") / f"{g}-diffusion"
    if not (model_dir / "model.safetensors").exists():
        print(f"sampling comparison skipped: {model_dir} not trained (run `dvc repro train_ddm@{g}-diffusion`)")
        return
    ddm = load_predictor(model_dir, template)
    test = kind_module("ddm").training_data(params, Path("data/simulate") / g, template, 0.0)[2]
    idx = np.linspace(0, len(test) - 1, min(args.windows, len(test))).astype(int)
    raw = [test.raw(i) for i in idx]
    hist = torch.from_numpy(np.stack([r[0] for r in raw]))
    truth = (hist[:, -1:] + torch.cumsum(torch.from_numpy(np.stack([r[1] for r in raw])), dim=1)).numpy()
    acts = torch.from_numpy(np.stack([r[2] for r in raw]))
    grasp = [r[3] for r in raw]
    rows = []
    eta = ddm.objective.eta  # the model's configured DDIM stochasticity (params: ddm.diffusion.eta)
    for name, steps, e in (("DDPM-full", ddm.objective.schedule.steps, 1.0), (f"DDIM-5 eta {eta:g}", 5, eta),
                           (f"DDIM-10 eta {eta:g}", 10, eta), (f"DDIM-20 eta {eta:g}", 20, eta)):
        t0 = time.perf_counter()
        out = ddm.predict(hist, grasp, acts, generator=torch.Generator().manual_seed(0), sample_steps=steps, eta=e)
        dt = time.perf_counter() - t0
        rows.append((name, dt, vertex_mse_m2(out[0].numpy(), truth)))
    base_t, base_mse = rows[0][1], rows[0][2]
    for name, dt, mse in rows:
        print(f"{name:>16}: {dt:.2f} s for {len(raw)} windows ({base_t / dt:.0f}x less time than DDPM-full), "
              f"held-out vertex MSE {mse * 1e6:.2f} mm^2 ({mse / base_mse - 1:+.1%} vs DDPM-full)")


if __name__ == "__main__":
    main()
