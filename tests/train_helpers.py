"""A tiny regression problem for tests/test_training.py, and a torchrun worker entry point.

Run as ``python -m torch.distributed.run --nproc_per_node=2 tests/train_helpers.py OUT
WEIGHTS STEPS BATCH ACCUM``: every rank trains, rank 0 writes the raw and EMA weights
to WEIGHTS (safetensors, keys prefixed ``raw.`` and ``ema.``, plus ``grad_norm`` per step).
"""

from __future__ import annotations

import os
import sys

import torch

N_ITEMS, N_IN = 64, 4


class Regression(torch.utils.data.Dataset):
    """y = sin(x @ w) + 0.5 x0^2 on fixed random inputs; items are dicts of tensors."""

    def __init__(self, n: int = N_ITEMS, seed: int = 123):
        g = torch.Generator().manual_seed(seed)
        self.x = torch.randn(n, N_IN, generator=g)
        w = torch.randn(N_IN, 1, generator=g)
        self.y = torch.sin(self.x @ w) + 0.5 * self.x[:, :1] ** 2

    def __len__(self):
        return len(self.x)

    def __getitem__(self, i):
        return {"x": self.x[i], "y": self.y[i]}


def config(**kw):
    """A TrainConfig for the toy problem: these test values, overridden by kw (TrainConfig has no defaults)."""
    from uniclothdiff.train.loop import ADAM_BETAS, TrainConfig

    base = dict(steps=40, batch_size=8, grad_accum=1, lr=1e-2, weight_decay=0.01, betas=ADAM_BETAS, warmup_steps=5,
                min_lr_ratio=0.1, clip_norm=1.0, ema_decay=0.999, precision="auto", checkpoint_every=10, log_every=5,
                val_every=0, seed=0)
    return TrainConfig(**{**base, **kw})


def make_model(seed: int = 0, dropout: float = 0.0) -> torch.nn.Module:
    """A small MLP with a LayerNorm (so both weight-decay groups exist)."""
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(N_IN, 32), torch.nn.LayerNorm(32), torch.nn.GELU(),
                               torch.nn.Dropout(dropout), torch.nn.Linear(32, 1))


def mse(model, batch, generator):
    """Deterministic loss: ignores the generator."""
    return torch.nn.functional.mse_loss(model(batch["x"]), batch["y"])


def noisy_mse(model, batch, generator):
    """Diffusion-like loss: input noise from the per-micro-batch generator."""
    noise = torch.randn(batch["x"].shape, generator=generator, device=batch["x"].device)
    return torch.nn.functional.mse_loss(model(batch["x"] + 0.05 * noise), batch["y"])


def val_mse(model):
    """Validation on the first 16 items."""
    data = Regression()
    with torch.no_grad():
        return {"mse": torch.nn.functional.mse_loss(model(data.x[:16]), data.y[:16]).item()}


def main(argv: list[str]) -> None:
    from safetensors.torch import save_file

    from uniclothdiff.train.loop import train

    torch.set_num_threads(1)
    out, weights, steps, batch, accum = argv[0], argv[1], int(argv[2]), int(argv[3]), int(argv[4])
    cfg = config(steps=steps, batch_size=batch, grad_accum=accum, lr=1e-2, warmup_steps=1, checkpoint_every=0,
                 log_every=1)
    model = make_model()
    res = train(model, Regression(), mse, cfg, out, device="cpu")
    if int(os.environ.get("RANK", "0")) == 0:  # train() updates model in place; res.model is the EMA
        tensors = {f"raw.{k}": v.detach().clone() for k, v in model.state_dict().items()}
        tensors.update({f"ema.{k}": v.detach().clone() for k, v in res.model.state_dict().items()})
        # Adam hides a wrongly scaled gradient; the logged pre-clip norm does not.
        tensors["grad_norm"] = torch.tensor([r["grad_norm"] for r in res.history if "grad_norm" in r])
        save_file(tensors, weights)


if __name__ == "__main__":
    main(sys.argv[1:])
