"""The train stages of every model kind: the kind's data, network and objective (its module, registry.kind_module),
the shared training loop, then EMA weights (safetensors + JSON, with the normalisation statistics) and metrics.

Building, saving and loading a model live in saved.py, which the serving path uses without importing the
training loop. Nothing here names a kind: a kind's record (registry.KINDS) and module say everything.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
import json
import os
import shutil
from pathlib import Path

import numpy as np
import torch

from .. import seeds
from ..data.cases import room
from ..data.episodes import read_episodes
from ..data.npz import sha256_file, write_json
from ..models.shape import edge_ratios, outside_share
from ..registry import KINDS, kind_module
from .checkpoint import code_fingerprint
from ..data.observations import read_observations
from .loop import ADAM_BETAS, TrainConfig, train
from .saved import load_predictor, make_net, make_predictor, model_config, save_model


@dataclass(frozen=True)
class PerceptionSource:
    """Where a dynamics train stage finds the DPM (its model folder) and the garment's fused observations:
    the perceived histories of its training and validation (its kind's use_perceived)."""

    dpm_dir: Path
    fuse_dir: Path


def train_config(mp, seed: int) -> TrainConfig:
    """TrainConfig from a model's params section (its training keys, train/config.py, under the same names);
    validation at every checkpoint."""
    own = {f.name: getattr(mp, f.name) for f in dataclasses.fields(TrainConfig) if f.name in type(mp).model_fields}
    return TrainConfig(**own, betas=ADAM_BETAS, val_every=mp.checkpoint_every, seed=seed)


def initial_net(params, kind: str, garment: str, variant: str, template, stats):
    """The untrained network of a model: its sizes from params, its weights drawn from the study seed."""
    return make_net(kind, kind_module(kind).net_config(params), template, stats,
                    seeds.init(params.seed, kind, garment, variant))


def vertex_mse_m2(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean over vertices (and frames) of the squared L2 distance (m^2)."""
    return float(np.mean(np.sum((np.asarray(pred) - np.asarray(truth)) ** 2, axis=-1)))


def validate(perception: bool, predictor, dataset, batch: int = 16, generator_seed: int = 0, max_items: int = 32,
             template=None) -> dict:
    """Held-out per-vertex MSE (m^2) of one prediction per item (DDIM for diffusion variants), over the
    dataset's windows (for dynamics models: the DDM's ddm.future steps, which every dynamics model trains on); for
    perception with the template, also the share of the estimates' edges outside models/shape.EDGE_RATIO_RANGE
    of their rest length (edges_outside, a fraction).

    At most max_items evenly spaced items, so that validating during training stays cheap.
    """
    if dataset is None or len(dataset) == 0:
        return {}
    g = torch.Generator().manual_seed(generator_seed)
    pick = np.unique(np.linspace(0, len(dataset) - 1, min(max_items, len(dataset))).astype(int))
    errs, outside = [], []
    for a in range(0, len(pick), batch):
        chunk = pick[a:a + batch]
        items = [dataset[i] for i in chunk]
        if perception:
            s = dataset.stats.pos_scale
            pts = torch.stack([it["points"] for it in items]) * s
            truth = torch.stack([it["target"] for it in items]) * s
            pred = predictor.predict(pts, generator=g)[0]
            if template is not None:
                outside.append(outside_share(edge_ratios(pred.numpy(), template.vertices, template.edges)))
        else:  # every dynamics model rolls out the same windows (val_steps future steps)
            raw = [dataset.raw(i) for i in chunk]
            hist = torch.from_numpy(np.stack([r[0] for r in raw]))
            truth = hist[:, -1:] + torch.cumsum(torch.from_numpy(np.stack([r[1] for r in raw])), dim=1)
            pred = predictor.rollout(hist, torch.from_numpy(np.stack([r[3] for r in raw])),
                                     torch.from_numpy(np.stack([r[2] for r in raw])), generator=g)[0]
        errs.append(((pred - truth) ** 2).sum(-1).flatten(1).mean(1))
    out = {"mse_m2": float(torch.cat(errs).mean())}
    if outside:
        out["edges_outside"] = float(np.concatenate(outside).mean())
    return out


def step_flops(net, dataset, loss_fn, batch_size: int, seed: int) -> int:
    """FLOPs of one training step (forward and backward of the loss on batch_size items) as torch's flop
    counter counts them: matrix products, convolutions and attention, not elementwise work; counted on the
    dataset's first item and scaled to the batch. On a copy of the network, with torch's global RNG left as
    it was."""
    from torch.utils.data import default_collate
    from torch.utils.flop_counter import FlopCounterMode

    # Matmul FLOPs grow linearly with the items: one item, scaled (a paper-scale batch would not fit).
    model = copy.deepcopy(net).train()
    with torch.random.fork_rng(devices=[]), FlopCounterMode(display=False) as counter:
        loss_fn(model, default_collate([dataset[0]]), torch.Generator().manual_seed(seed)).backward()
    return int(round(counter.get_total_flops() * batch_size))


def _fresh_checkpoints(work: Path, fingerprint: dict) -> None:
    """Keep a checkpoint folder only if it belongs to this exact run (params, data); else empty it.

    A run killed halfway resumes from its checkpoint; a run with other params must not.
    """
    tag = work / "fingerprint.json"
    if work.exists() and (not tag.exists() or json.loads(tag.read_text()) != fingerprint):
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    write_json(tag, fingerprint)


def fit(params, kind: str, garment: str, variant: str, template, data_dir: Path, model_dir: Path,
        metrics_path: Path, live_dir: Path, work_dir: Path, perception: PerceptionSource | None = None) -> dict:
    """Train one model; write model_dir/model.{safetensors,json}, the metrics JSON and dvclive logs.

    kind is one of registry.KINDS; variant one of its train_variants (diffusion or regression for the DPM and
    DDM, regression otherwise). The initial weights come from the study seed (seeds.init of the kind,
    garment and variant). A dynamics model given the perception source trains on perceived histories
    (ddm.perceived_share of its windows). Every dynamics model validates with the evaluate stage's protocol
    at the test's horizon, from true and (given the perception source) perceived histories (val_rollout_*
    metrics). Each model is the checkpoint (EMA weights) its validation scores lowest (selected_step): the
    rollout MSE's mean over the histories for a dynamics model, the held-out MSE of one prediction per item
    for perception.
    """
    mp, record, module = getattr(params, kind), KINDS[kind], kind_module(kind)
    hand = params.simulate.hand_radius_m if params.simulate.embodiment == "hand" else 0.0
    train_ds, val_ds, test_ds = module.training_data(params, data_dir, template, hand)
    val_estimates = None
    if perception is not None and hasattr(module, "use_perceived"):  # the DPM's errors in the histories
        val_estimates = module.use_perceived(params, load_predictor(perception.dpm_dir, template),
                                             read_observations(perception.fuse_dir), train_ds, val_ds)
    config = model_config(params, kind, garment, variant, template, hand)
    net = initial_net(params, kind, garment, variant, template, train_ds.stats)
    predictor = make_predictor(net, train_ds.stats, config, params, template)
    horizon = params.evaluate.horizon.get(garment)
    rollout = (not record.perception and val_ds is not None and horizon is not None
               and hasattr(module, "rollout_validation") and room(val_ds.episodes, predictor.history) >= 1)
    if rollout:  # the evaluate stage's protocol on the validation episodes, at the test's horizon
        horizon = module.evaluated_horizon(read_episodes(data_dir, split="test"), predictor.history, horizon)
    # Every model keeps the checkpoint its validation scores best: the rollout protocol's mean over true and
    # perceived histories where there is one, else the held-out MSE of one prediction per item.
    select = None if not val_ds else "rollout_mse_m2" if rollout else "mse_m2"
    # Each variant reads its own recipe only (dvc.yaml lists dpm/ddm.<variant> for it), and no inference knob.
    unread = {"commit", "track_steps"} | (set(record.train_variants) - {variant})
    fingerprint = {"kind": kind, "params": mp.model_dump(mode="json", exclude=unread), "seed": params.seed,
                   "variant": variant, "net": config["net"],
                   "data": sha256_file(Path(data_dir) / "manifest.json"), "code": code_fingerprint(),
                   "perception": None if perception is None else
                   [sha256_file(Path(perception.dpm_dir) / "model.safetensors"),
                    sha256_file(Path(perception.fuse_dir) / "manifest.json"), params.ddm.perceived_share,
                    params.dpm.track_steps],
                   "selection": [select, horizon if rollout else None]}  # what chooses the saved checkpoint
    if int(os.environ.get("RANK", "0")) == 0:
        _fresh_checkpoints(work_dir, fingerprint)
    loss = predictor.loss
    if getattr(train_ds, "augment", None):  # the DPM's augmentation draws from the step's generator
        loss = lambda n, batch, gen: predictor.loss(n, train_ds.augment_batch(batch, gen), gen)  # noqa: E731
    wrap = lambda n: make_predictor(n, train_ds.stats, config)  # noqa: E731

    def val_fn(model) -> dict:
        scores = validate(record.perception, wrap(model), val_ds, template=template)
        if rollout:
            scores.update({f"rollout_{k}": v for k, v in module.rollout_validation(
                wrap(model), val_ds.episodes, val_estimates, horizon, None, params.seed).items()})
        return scores

    flops = step_flops(net, train_ds, loss, mp.batch_size, params.seed)
    result = train(net, train_ds, loss, train_config(mp, params.seed), work_dir, val_fn=val_fn if val_ds else None,
                   live_dir=live_dir, select=select)
    if int(os.environ.get("RANK", "0")) != 0:
        return {}
    val = val_fn(result.model) if val_ds else {}
    save_model(model_dir, result.model, config, train_ds.stats)
    metrics = {"val_mse_m2": val.get("mse_m2"), **({"val_edges_outside": val["edges_outside"]} if "edges_outside" in val else {}), "final_train_loss": result.final_loss, "steps": result.steps_done,
               "selected_step": result.selected["step"] if result.selected else None,
               "train_items": len(train_ds), "val_items": len(val_ds) if val_ds else 0,
               "test_items": len(test_ds) if test_ds else 0,
               "parameters": sum(p.numel() for p in net.parameters()),
               "batch_size": mp.batch_size, "train_step_flops": flops, "train_flops": flops * result.steps_done}
    if not record.perception:  # the training data's size in the paper's unit (the scaling study's axis)
        metrics["train_transitions"] = int(sum(e.n_steps for e in train_ds.episodes))
        metrics.update({f"val_{k}": v for k, v in val.items() if k.startswith("rollout_")})
    metrics_path.parent.mkdir(parents=True, exist_ok=True)
    write_json(metrics_path, metrics)
    # Throughput is a measured time, not a result: it goes to the stage's timing file (a resumed run's
    # training time is the sum of its pieces), so that metrics are a function of the inputs.
    return {**metrics, "train_samples_per_s": result.steps_done * mp.batch_size / result.train_s
            if result.train_s else None}


def summary(ref, m: dict) -> str:
    """The train stage's one-line summary of a model (registry.ModelRef) from fit's metrics."""
    val = "n/a" if m["val_mse_m2"] is None else f"{m['val_mse_m2'] * 1e6:.1f} mm^2"
    return (f"train_{ref.kind} {ref.item}: {m['steps']} steps on {m['train_items']} items, "
            f"{m['parameters'] / 1e6:.2f}M parameters, {m['train_samples_per_s'] or 0:.1f} samples/s, "
            f"validation vertex MSE {val}")
