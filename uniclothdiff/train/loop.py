"""One training loop for every model of the project, in one process or under torchrun (DDP).

``train(model, dataset, loss_fn, cfg, out_dir)`` runs AdamW with linear warm-up and
cosine decay, gradient accumulation and clipping, an fp32 EMA of the weights, optional
bf16 autocast, rank-0 checkpoints in ``out_dir/checkpoint/`` (safetensors + JSON, see
``uniclothdiff.checkpoint``) and optional dvclive logging.  Everything random is a pure
function of (seed, step, rank, micro-batch): the data order, the generator handed to
``loss_fn`` and the global torch RNG (reseeded every step, so dropout is reproducible
too).  Hence a run resumed from a checkpoint ends with bitwise the same weights as an
uninterrupted one on the same hardware and world size.  With ``select`` (a key of what
``val_fn`` returns), the loop keeps the EMA weights of the validation with the lowest value
(the first of equals; the checkpoint carries them) and returns those: the checkpoint that
validation chooses, not the last.  The checkpoint also holds every
logged row, and the dvclive folder is rewritten from them on every run, so the curves
survive a resume, and a run that finds a finished checkpoint trains nothing but still
returns the same model, loss and history (and rewrites the same curves).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Mapping

import torch
import torch.distributed as dist
from torch.utils.data import Dataset, default_collate

from . import checkpoint as ckpt
from .checkpoint import CheckpointError, load_weights, save_weights
from .live import log_row, open_live
from .selection import Selection
from ..seeds import derive_seed  # the training streams (seeds.py)

__all__ = ["CheckpointError", "TrainConfig", "TrainResult", "batch_indices", "derive_seed", "ema_decay_at",
           "load_weights", "lr_factor", "micro_batch_size", "save_weights", "train"]

PRECISIONS = ("auto", "fp32", "bf16")
# Changing these between a run and its resume cannot change the weights (val_every can change which checkpoint
# a selection keeps, so it is free only without one: _check_resume).
_RESUME_FREE = ("checkpoint_every", "log_every", "val_every")

LossFn = Callable[[torch.nn.Module, Mapping[str, Any], torch.Generator], torch.Tensor]


# AdamW's (beta1, beta2): torch's defaults, which the paper does not change; not a study knob, so no params
# key (fitting.train_config passes it).
ADAM_BETAS = (0.9, 0.999)


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters of one run; batch_size is the global batch per optimizer step.

    No defaults: the train stages build it by keyword from a validated params section
    (fitting.train_config), where the ranges and batch_size % grad_accum are checked.
    """

    steps: int
    batch_size: int
    grad_accum: int
    lr: float
    weight_decay: float
    betas: tuple[float, float]
    warmup_steps: int
    min_lr_ratio: float
    clip_norm: float | None
    ema_decay: float
    precision: str  # one of PRECISIONS
    checkpoint_every: int
    log_every: int
    val_every: int
    seed: int

    def __post_init__(self):
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))  # YAML gives lists


@dataclass
class TrainResult:
    """The EMA model (a copy, eval mode) and how the run went."""

    model: torch.nn.Module
    final_loss: float
    history: list[dict] = field(default_factory=list)
    steps_done: int = 0
    resumed_from: int | None = None
    train_s: float = 0.0  # seconds the steps up to the last checkpoint took, summed over resumed runs
    selected: dict | None = None  # with select: {"step", "value"} of the validation whose weights model holds


# ----------------------------------------------------------------------------- pure pieces

def lr_factor(step: int, cfg: TrainConfig) -> float:
    """LR multiplier at 0-based optimizer step: linear warm-up, then cosine to min_lr_ratio."""
    if step < cfg.warmup_steps:
        return (step + 1) / cfg.warmup_steps
    span = cfg.steps - 1 - cfg.warmup_steps  # the last step lands exactly on min_lr_ratio
    progress = min(1.0, (step - cfg.warmup_steps) / span) if span > 0 else 1.0
    return cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def ema_decay_at(t: int, cfg: TrainConfig) -> float:
    """EMA decay after 0-based step t: min(ema_decay, (1+t)/(10+t))."""
    return min(cfg.ema_decay, (1 + t) / (10 + t))


def micro_batch_size(cfg: TrainConfig, world_size: int = 1) -> int:
    """Items per micro-batch per rank; raises if the global batch does not split evenly."""
    parts = world_size * cfg.grad_accum
    if cfg.batch_size % parts:
        raise ValueError(f"batch_size {cfg.batch_size} is not divisible by world_size x grad_accum "
                         f"= {world_size} x {cfg.grad_accum}")
    return cfg.batch_size // parts


@lru_cache(maxsize=4)
def _epoch_order(seed: int, epoch: int, n_items: int) -> torch.Tensor:
    return torch.randperm(n_items, generator=torch.Generator().manual_seed(derive_seed("order", seed, epoch)))


def batch_indices(step: int, cfg: TrainConfig, n_items: int, rank: int = 0,
                  world_size: int = 1) -> list[list[int]]:
    """Dataset indices of each micro-batch of a rank at a step (global slice rank*A + m)."""
    per = micro_batch_size(cfg, world_size)
    out = []
    for m in range(cfg.grad_accum):
        start = step * cfg.batch_size + (rank * cfg.grad_accum + m) * per
        pos = torch.arange(start, start + per)
        epoch = pos // n_items  # a global batch may straddle two epochs
        idx = torch.empty_like(pos)
        for e in epoch.unique().tolist():
            sel = epoch == e
            idx[sel] = _epoch_order(cfg.seed, e, n_items)[pos[sel] % n_items]
        out.append(idx.tolist())
    return out


# ----------------------------------------------------------------------------- machinery

@dataclass
class _Dist:
    rank: int = 0
    world: int = 1
    owned: bool = False  # we called init_process_group, so we tear it down


def _init_dist(device) -> tuple[_Dist, torch.device]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if device is None:
        device = torch.device("cuda", local) if torch.cuda.is_available() else torch.device("cpu")
    device = torch.device(device)
    if device.type == "cuda" and device.index is None:
        device = torch.device("cuda", local)
    if world <= 1:
        return _Dist(), device
    if device.type == "cuda":
        torch.cuda.set_device(device)
    owned = not dist.is_initialized()
    if owned:
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return _Dist(dist.get_rank(), dist.get_world_size(), owned), device


def _use_bf16(device: torch.device, precision: str) -> bool:
    if precision == "bf16":
        return True
    return precision == "auto" and device.type == "cuda" and torch.cuda.is_bf16_supported()


def _to_device(batch, device: torch.device):
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, Mapping):
        return {k: _to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, (list, tuple)):
        return type(batch)(_to_device(v, device) for v in batch)
    return batch


class _Ema:
    """fp32 shadow copy of a model, updated in place after every optimizer step."""

    def __init__(self, model: torch.nn.Module):
        self.model = copy.deepcopy(model).float().eval().requires_grad_(False)
        for p in self.model.parameters():
            p.grad = None
        params, buffers = dict(model.named_parameters()), dict(model.named_buffers())
        self._params = [(e, params[n]) for n, e in self.model.named_parameters()]
        self._buffers = [(e, buffers[n]) for n, e in self.model.named_buffers()]

    @torch.no_grad()
    def copy_from_model(self) -> None:
        for e, r in self._params + self._buffers:
            e.copy_(r)

    @torch.no_grad()
    def update(self, decay: float) -> None:
        if self._params:
            torch._foreach_lerp_([e for e, _ in self._params],
                                 [r.detach().float() for _, r in self._params], 1.0 - decay)
        for e, r in self._buffers:  # running statistics are copied, not averaged
            e.copy_(r)


def _make_optimizer(model: torch.nn.Module, cfg: TrainConfig, device: torch.device) -> torch.optim.AdamW:
    decay, plain = [], []
    for p in model.parameters():
        if p.requires_grad:  # biases and norm gains are not decayed
            (decay if p.ndim >= 2 else plain).append(p)
    groups = [{"params": ps, "weight_decay": wd} for ps, wd in ((decay, cfg.weight_decay), (plain, 0.0)) if ps]
    impl = {"fused": True} if device.type == "cuda" else {"foreach": True}
    return torch.optim.AdamW(groups, lr=cfg.lr, betas=cfg.betas, **impl)


def _config_json(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _check_resume(state: dict, cfg: TrainConfig, folder: Path, select: str | None = None) -> None:
    old, new = state["config"], _config_json(cfg)
    free = set(_RESUME_FREE) - ({"val_every"} if select else set())  # a selection depends on what was validated
    changed = [f"{k}: {old.get(k)!r} -> {new[k]!r}" for k in new if k not in free and old.get(k) != new[k]]
    if changed:
        raise CheckpointError(f"{folder} was written with another config ({'; '.join(changed)}); "
                              f"use a new out_dir or delete the checkpoint")


def _all_same(value: int, device: torch.device) -> bool:
    t = torch.tensor([value, -value], dtype=torch.int64, device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return int(t[0]) == value and int(t[1]) == -value


# ----------------------------------------------------------------------------- the loop

def train(model: torch.nn.Module, dataset: Dataset, loss_fn: LossFn, cfg: TrainConfig, out_dir, *,
          val_fn: Callable[[torch.nn.Module], Mapping[str, float]] | None = None, live_dir=None,
          device=None, stop_after: int | None = None, select: str | None = None) -> TrainResult:
    """Train model in place (resuming from out_dir/checkpoint if present); return the EMA copy, or with
    select (a key of val_fn's result, lower is better) the EMA weights of the best validation."""
    if select is not None and val_fn is None:
        raise ValueError("select needs a val_fn")
    dd, device = _init_dist(device)
    try:
        return _train(model, dataset, loss_fn, cfg, Path(out_dir), val_fn, live_dir, device, stop_after, dd,
                      select)
    finally:
        if dd.owned:
            dist.destroy_process_group()


def _train(model, dataset, loss_fn, cfg, out_dir, val_fn, live_dir, device, stop_after, dd, select) -> TrainResult:
    n_items = len(dataset)
    if n_items < 1:
        raise ValueError("dataset is empty")
    micro_batch_size(cfg, dd.world)
    if device.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    bf16 = _use_bf16(device, cfg.precision)
    raw = ckpt.unwrap(model).to(device)
    ema = _Ema(raw)  # copied before DDP adds its hooks to raw's parameters
    fwd = model
    if dd.world > 1:
        ids = [device.index] if device.type == "cuda" else None
        fwd = torch.nn.parallel.DistributedDataParallel(model, device_ids=ids)
        ema.copy_from_model()  # DDP broadcast rank 0's weights; the EMA must start from them too
    opt = _make_optimizer(raw, cfg, device)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, cfg))

    found = ckpt.find_checkpoint(out_dir)
    state = ckpt.read_training_state(found) if found else None
    if state is not None:
        _check_resume(state, cfg, found, select)
        ckpt.load_training(found, state, model=raw, ema=ema.model, optimizer=opt, scheduler=sched)
    start = int(state["step"]) if state else 0
    if dd.world > 1 and not _all_same(start, device):
        raise CheckpointError(f"ranks found different checkpoints in {out_dir} (is it on a shared filesystem?)")
    stop = cfg.steps if stop_after is None else max(start, min(cfg.steps, stop_after))

    history: list[dict] = list(state.get("log", [])) if state else []  # every row logged since step 0
    final_loss = float(state.get("loss", math.nan)) if state else math.nan
    train_s = float(state.get("train_s", 0.0)) if state else 0.0
    selection = Selection.resumed(select, found, state)
    live = open_live(live_dir, history) if dd.rank == 0 and live_dir is not None else None
    if dd.rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
        ckpt.remove_stale(out_dir)
    from tqdm import tqdm

    bar = tqdm(total=cfg.steps, initial=start, disable=dd.rank != 0 or start >= stop, file=sys.stderr,
               desc="train", dynamic_ncols=True, mininterval=1.0)
    params = [p for p in raw.parameters() if p.requires_grad]
    fwd.train()
    t0 = time.perf_counter() - train_s  # train_s counts on from the checkpoint's
    try:
        for step in range(start, stop):
            done = step + 1
            loss_sum = _accumulate(fwd, dataset, loss_fn, cfg, step, dd, device, bf16)
            if cfg.clip_norm is not None:
                grad_norm = torch.nn.utils.clip_grad_norm_(params, cfg.clip_norm)
            else:
                grad_norm = torch.nn.utils.get_total_norm([p.grad for p in params if p.grad is not None])
            lr = sched.get_last_lr()[0]
            opt.step()
            sched.step()
            opt.zero_grad(set_to_none=True)
            ema.update(ema_decay_at(step, cfg))

            is_log = cfg.log_every > 0 and done % cfg.log_every == 0
            is_ckpt = done == stop or (cfg.checkpoint_every > 0 and done % cfg.checkpoint_every == 0)
            is_val = val_fn is not None and (
                done == cfg.steps or (cfg.val_every > 0 and done % cfg.val_every == 0))
            row: dict[str, Any] = {}
            if is_log or is_ckpt or done == cfg.steps:  # the same steps on every rank: all_reduce is safe
                if dd.world > 1:
                    dist.all_reduce(loss_sum)
                final_loss = loss_sum.item() / (dd.world * cfg.grad_accum)
                if not math.isfinite(final_loss):  # before a checkpoint could save broken weights
                    raise FloatingPointError(f"loss is {final_loss} at step {done}")
                bar.set_postfix(loss=f"{final_loss:.4g}", lr=f"{lr:.3g}", refresh=False)
            if is_log or done == cfg.steps:
                row.update({"train/loss": final_loss, "lr": lr, "grad_norm": float(grad_norm)})
            if is_val and dd.rank == 0:
                with torch.no_grad():
                    scores = {k: float(v) for k, v in val_fn(ema.model).items()}
                row.update({f"val/{k}": v for k, v in scores.items()})
                ema.model.eval()  # in case val_fn switched modes
                if selection is not None:
                    selection.offer(scores, done, ema.model)
            if row:
                history.append({"step": done, **row})
                if live is not None:
                    log_row(live, history[-1])
            if is_ckpt and dd.rank == 0:
                train_s = time.perf_counter() - t0
                ckpt.save_training(out_dir, model=raw, ema=ema.model, optimizer=opt, scheduler=sched, state={
                    "step": done, "epoch": done * cfg.batch_size // n_items, "loss": final_loss,
                    "world_size": dd.world, "config": _config_json(cfg), "log": history,
                    "train_s": train_s, "best": selection and selection.best},
                    best=selection and selection.weights)
            bar.update(1)
    finally:
        bar.close()
        if live is not None:
            live.end()
    if dd.world > 1:  # nobody returns before rank 0 has the final checkpoint on disk
        dist.barrier(device_ids=[device.index]) if device.type == "cuda" else dist.barrier()
    done = max(start, stop)
    history.append({"step": done, "summary": (
        f"{'stopped' if done < cfg.steps else 'finished'} at step {done}/{cfg.steps}"
        f"{f' (resumed from {start})' if state else ''}: loss {final_loss:.4g}, global batch "
        f"{cfg.batch_size} = {dd.world} rank(s) x {cfg.grad_accum} micro-batch(es) x "
        f"{micro_batch_size(cfg, dd.world)}, {'bf16' if bf16 else 'fp32'} on {device.type}")})
    if selection is None:
        return TrainResult(ema.model, final_loss, history, done, start if state else None, train_s)
    return TrainResult(selection.chosen(ema.model, out_dir / ckpt.CHECKPOINT_DIR / ckpt.BEST_FILE), final_loss,
                       history, done, start if state else None, train_s, selection.best)


def _accumulate(fwd, dataset, loss_fn, cfg, step, dd, device, bf16) -> torch.Tensor:
    """Forward/backward every micro-batch of this rank at step; return the sum of their losses."""
    torch.manual_seed(derive_seed("torch", cfg.seed, step, dd.rank))  # dropout etc. resume-exact
    loss_sum = torch.zeros((), device=device)
    micro = batch_indices(step, cfg, len(dataset), dd.rank, dd.world)
    for m, idx in enumerate(micro):
        batch = _to_device(default_collate([dataset[i] for i in idx]), device)
        gen = torch.Generator(device=device)
        gen.manual_seed(derive_seed("noise", cfg.seed, step, dd.rank * cfg.grad_accum + m))
        # Only the last micro-batch all-reduces; DDP averages over ranks, we over micro-batches.
        sync = dd.world == 1 or m == len(micro) - 1
        with contextlib.nullcontext() if sync else fwd.no_sync():
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                loss = loss_fn(fwd, batch, gen)
            if loss.ndim != 0:
                raise ValueError(f"loss_fn must return a scalar tensor, got shape {tuple(loss.shape)}")
            (loss.float() / cfg.grad_accum).backward()
        loss_sum += loss.detach().float()
    return loss_sum
