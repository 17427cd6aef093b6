"""Parameter counts of every preset and forward+backward time of one at batch 8 (run: python tests/models/bench_models.py [preset])."""
import sys
import time

import torch
from conftest import grid_template

from uniclothdiff.models.networks import PRESETS, DynamicsNet, PerceptionNet


def step_time(net, inputs, reps=5):
    """Median seconds of forward + backward of a mean-square loss."""
    times = []
    for _ in range(reps + 1):
        start = time.perf_counter()
        net(*inputs).square().mean().backward()
        times.append(time.perf_counter() - start)
    return sorted(times[1:])[reps // 2]


def main(preset="small", b=8, n_points=2048, h=3, f=5):
    template = grid_template(n=25, n_patches=32)
    v = len(template[0])
    for name in PRESETS:
        counts = [sum(p.numel() for p in cls.from_preset(name, *template).parameters())
                  for cls in (PerceptionNet, DynamicsNet)]
        print(f"{name:>6}: PerceptionNet {counts[0]:>12,}  DynamicsNet {counts[1]:>12,} parameters")
    dpm = PerceptionNet.from_preset(preset, *template)
    ddm = DynamicsNet.from_preset(preset, *template, n_history=h, n_future=f)
    dpm_in = (torch.randn(b, v, 3), torch.rand(b) * 1000, torch.randn(b, n_points, 3))
    ddm_in = (torch.randn(b, f, v, 3), torch.rand(b) * 1000, torch.randn(b, h, v, 3), torch.zeros(b, v),
              torch.randn(b, f, 3))
    for threads in sorted({1, torch.get_num_threads()}):
        torch.set_num_threads(threads)
        print(f"{preset}, B={b}, V={v}, P={len(template[2])}, {threads} thread(s): "
              f"PerceptionNet (N={n_points}) {step_time(dpm, dpm_in):.3f} s, "
              f"DynamicsNet (H={h}, F={f}) {step_time(ddm, ddm_in):.3f} s per forward+backward")


if __name__ == "__main__":
    main(*sys.argv[1:2])
