"""The train_dpm / train_ddm stages: data, network and objective from params, the shared training
loop, then EMA weights (safetensors + JSON, with the normalisation statistics) and metrics."""
from __future__ import annotations

import inspect
import json
import os
import shutil
from pathlib import Path

import numpy as np
import torch

from .config import ConfigError
from .data.datasets import DynamicsStats, PerceptionStats, dynamics_splits, perception_splits
from .data.npz import sha256_file, write_json
from .models.networks import PRESETS, DynamicsNet, PerceptionNet
from .models.predictors import DynamicsPredictor, PerceptionPredictor
from .checkpoint import load_stats
from .training import TrainConfig, load_weights, save_weights, train

NETS = {"dpm": PerceptionNet, "ddm": DynamicsNet}


def build_net(kind: str, net_params, template, extra: dict | None = None):
    """The network of a model kind at the preset's sizes with the params' overrides."""
    cls = NETS[kind]
    allowed = sorted(set(inspect.signature(cls.__init__).parameters) & set(PRESETS[net_params.preset]))
    for key in net_params.overrides:
        if key not in allowed:
            raise ConfigError(f"params.yaml: {kind}.net.overrides.{key}: unknown size (allowed: {', '.join(allowed)})")
    sizes = {**net_params.overrides, **(extra or {})}
    torch.manual_seed(0)  # the same initial weights for a given seed of the study (set again by train)
    return cls.from_preset(net_params.preset, template.vertices, template.patch_of_vertex, template.patch_centres,
                           **sizes)


def train_config(mp, seed: int) -> TrainConfig:
    """TrainConfig from a dpm/ddm params section."""
    return TrainConfig(steps=mp.steps, batch_size=mp.batch_size, grad_accum=mp.grad_accum, lr=mp.lr,
                       weight_decay=mp.weight_decay, warmup_steps=mp.warmup_steps, min_lr_ratio=mp.min_lr_ratio,
                       clip_norm=mp.clip_norm, ema_decay=mp.ema_decay, precision=mp.precision,
                       checkpoint_every=mp.checkpoint_every, log_every=mp.log_every,
                       val_every=mp.checkpoint_every, seed=seed)


KINDS = ("dpm", "ddm", "gnn", "template_fit")
PERCEPTION = ("dpm", "template_fit")  # fused cloud -> mesh; the others: history + actions -> future meshes


def net_config(params, kind: str) -> dict:
    """The JSON-able sizes a saved model is rebuilt from."""
    mp = getattr(params, kind)
    if kind == "dpm":
        return {"preset": mp.net.preset, "overrides": dict(mp.net.overrides)}
    if kind == "ddm":
        return {"preset": mp.net.preset, "overrides": dict(mp.net.overrides), "n_history": mp.history,
                "n_future": mp.future}
    if kind == "gnn":
        return {k: getattr(mp, k) for k in ("particles", "radius_m", "topk", "hidden", "message_steps", "history",
                                            "rollout_steps")}
    return {k: getattr(mp, k) for k in ("hidden", "layers", "groups", "group_size")}


def make_net(kind: str, cfg: dict, template, stats):
    """The network of a model kind from its saved sizes (the GNN's length scales come from the stats)."""
    from .baselines.gnn import ParticleGNN
    from .baselines.template_fit import TemplateFitNet
    from .config import NetParams

    torch.manual_seed(0)  # the same initial weights for a given seed of the study (set again by train)
    if kind in ("dpm", "ddm"):
        extra = {} if kind == "dpm" else {"n_history": cfg["n_history"], "n_future": cfg["n_future"]}
        return build_net(kind, NetParams(preset=cfg["preset"], overrides=cfg["overrides"]), template, extra)
    if kind == "gnn":
        s = stats.pos_scale
        return ParticleGNN(template.vertices, cfg["particles"], cfg["radius_m"] / s, cfg["topk"], cfg["hidden"],
                           cfg["message_steps"], cfg["history"], vel_scale=np.asarray(stats.disp_std) / s)
    return TemplateFitNet(template.vertices, template.edges, cfg["hidden"], cfg["layers"], cfg["groups"],
                          cfg["group_size"])


def make_predictor(kind: str, net, variant: str, stats, diffusion=None, hand_radius_m: float = 0.0,
                   regression=None):
    """A network wrapped with its objective and world-frame inference. A DPM or DDM reads the
    diffusion settings for the diffusion variant and the regression settings for the other one."""
    from .baselines.gnn import GNNPredictor
    from .baselines.template_fit import TemplateFitPredictor

    d = diffusion if variant == "diffusion" else None
    sched = (d.steps, d.schedule, d.sample_steps, d.eta) if d is not None else ()
    loss = regression.loss if variant == "regression" and regression is not None else "mse"
    if kind == "dpm":
        return PerceptionPredictor(net, variant, stats, *sched, regression_loss=loss)
    if kind == "ddm":
        return DynamicsPredictor(net, variant, stats, *sched, hand_radius_m=hand_radius_m, regression_loss=loss)
    if kind == "gnn":
        return GNNPredictor(net, stats, hand_radius_m)
    return TemplateFitPredictor(net, stats)


def splits(params, kind: str, data_dir: Path, hand_radius_m: float = 0.0):
    """Train / validation / test datasets of a model kind (statistics from the training split)."""
    from .baselines.gnn import GNNWindows

    mp = getattr(params, kind)
    if kind in PERCEPTION:
        return perception_splits(data_dir, mp.val_fraction)
    if kind == "ddm":
        return dynamics_splits(data_dir, mp.history, mp.future, mp.val_fraction, hand_radius_m)
    return dynamics_splits(data_dir, mp.history, mp.rollout_steps, mp.val_fraction, hand_radius_m, GNNWindows)


def vertex_mse_m2(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean over vertices (and frames) of the squared L2 distance (m^2)."""
    return float(np.mean(np.sum((np.asarray(pred) - np.asarray(truth)) ** 2, axis=-1)))


def validate(kind: str, predictor, dataset, batch: int = 16, generator_seed: int = 0, max_items: int = 32) -> dict:
    """Held-out per-vertex MSE (m^2) of one prediction per item (DDIM for diffusion variants).

    At most max_items evenly spaced items, so that validating during training stays cheap.
    """
    if dataset is None or len(dataset) == 0:
        return {}
    g = torch.Generator().manual_seed(generator_seed)
    pick = np.unique(np.linspace(0, len(dataset) - 1, min(max_items, len(dataset))).astype(int))
    errs = []
    for a in range(0, len(pick), batch):
        chunk = pick[a:a + batch]
        items = [dataset[i] for i in chunk]
        if kind in PERCEPTION:
            s = dataset.stats.pos_scale
            pts = torch.stack([it["points"] for it in items]) * s
            truth = torch.stack([it["target"] for it in items]) * s
            pred = predictor.predict(pts, generator=g)[0]
        else:
            raw = [dataset.raw(i) for i in chunk]
            hist = torch.from_numpy(np.stack([r[0] for r in raw]))
            truth = hist[:, -1:] + torch.cumsum(torch.from_numpy(np.stack([r[1] for r in raw])), dim=1)
            pred = predictor.predict(hist, [r[3] for r in raw], torch.from_numpy(np.stack([r[2] for r in raw])),
                                     generator=g)[0]
        errs.append(((pred - truth) ** 2).sum(-1).flatten(1).mean(1))
    return {"mse_m2": float(torch.cat(errs).mean())}


def code_fingerprint() -> str:
    """sha256 of the package's source: a checkpoint written by other code is never resumed."""
    import hashlib

    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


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
        metrics_path: Path, live_dir: Path, work_dir: Path) -> dict:
    """Train one model; write model_dir/model.{safetensors,json}, the metrics JSON and dvclive logs.

    kind is one of KINDS; variant is diffusion or regression for the DPM and DDM, regression otherwise.
    """
    mp = getattr(params, kind)
    hand = params.simulate.hand_radius_m if params.simulate.embodiment == "hand" else 0.0
    train_ds, val_ds, test_ds = splits(params, kind, data_dir, hand)
    cfg = net_config(params, kind)
    net = make_net(kind, cfg, template, train_ds.stats)
    # Each variant reads its own recipe only (dvc.yaml lists dpm/ddm.<variant> for it), and no inference knob.
    diffusion = getattr(mp, "diffusion", None) if variant == "diffusion" else None
    regression = getattr(mp, "regression", None) if variant == "regression" else None
    unread = {"commit", "regression" if variant == "diffusion" else "diffusion"}
    predictor = make_predictor(kind, net, variant, train_ds.stats, diffusion, hand, regression)
    fingerprint = {"kind": kind, "params": mp.model_dump(mode="json", exclude=unread), "seed": params.seed,
                   "variant": variant,
                   "data": sha256_file(Path(data_dir) / "manifest.json"), "code": code_fingerprint()}
    if int(os.environ.get("RANK", "0")) == 0:
        _fresh_checkpoints(work_dir, fingerprint)
    val_kind = "dpm" if kind in PERCEPTION else "ddm"
    result = train(net, train_ds, predictor.loss, train_config(mp, params.seed), work_dir,
                   val_fn=lambda ema: validate(val_kind, make_predictor(kind, ema, variant, train_ds.stats, diffusion,
                                                                        hand, regression), val_ds),
                   live_dir=live_dir)
    if int(os.environ.get("RANK", "0")) != 0:
        return {}
    val = validate(val_kind, make_predictor(kind, result.model, variant, train_ds.stats, diffusion, hand, regression),
                   val_ds)
    save_model(model_dir, result.model, kind, garment, variant, cfg, train_ds.stats, template, diffusion, hand,
               regression)
    metrics = {"val_mse_m2": val.get("mse_m2"), "final_train_loss": result.final_loss, "steps": result.steps_done,
               "train_items": len(train_ds), "val_items": len(val_ds) if val_ds else 0,
               "test_items": len(test_ds) if test_ds else 0,
               "parameters": sum(p.numel() for p in net.parameters())}
    metrics_path.parent.mkdir(parents=True, exist_ok=True)
    write_json(metrics_path, metrics)
    # Throughput is a measured time, not a result: it goes to the stage's timing file (a resumed run's
    # training time is the sum of its pieces), so that the metrics are a function of the inputs.
    return {**metrics, "train_samples_per_s": result.steps_done * mp.batch_size / result.train_s
            if result.train_s else None}


def save_model(model_dir: Path, net, kind: str, garment: str, variant: str, cfg: dict, stats, template,
               diffusion=None, hand_radius_m: float = 0.0, regression=None) -> None:
    """Weights, normalisation statistics and everything load_predictor needs to rebuild the model."""
    config = {"kind": kind, "garment": garment, "variant": variant, "net": cfg,
              "diffusion": diffusion.model_dump() if diffusion else None,
              **({"regression": regression.model_dump()} if regression else {}),
              "hand_radius_m": hand_radius_m, "n_vertices": template.n_vertices}
    Path(model_dir).mkdir(parents=True, exist_ok=True)
    save_weights(net, Path(model_dir) / "model", config, stats.as_tensors())


def load_predictor(model_dir: Path, template):
    """A trained model (EMA weights) from a train stage output, ready to predict; its config as .config."""
    from .config import DiffusionParams, RegressionParams

    cfg = load_weights(None, Path(model_dir) / "model", config_only=True)[0]
    kind = cfg["kind"]
    if kind not in KINDS:
        raise ValueError(f"{model_dir}: model kind {kind!r} is not one of {KINDS}")
    if cfg["n_vertices"] != template.n_vertices:
        raise ValueError(f"{model_dir}: trained for {cfg['n_vertices']} vertices, the template has "
                         f"{template.n_vertices}")
    stats_cls = PerceptionStats if kind in PERCEPTION else DynamicsStats
    # The GNN's length scales depend on the stats: read them before building the network.
    tensors = load_stats(Path(model_dir) / "model")
    stats = stats_cls.from_tensors(tensors)
    net = make_net(kind, cfg["net"], template, stats)
    load_weights(net, Path(model_dir) / "model")
    d = DiffusionParams(**cfg["diffusion"]) if cfg["diffusion"] else None
    r = RegressionParams(**cfg["regression"]) if cfg.get("regression") else None
    predictor = make_predictor(kind, net.eval(), cfg["variant"], stats, d, cfg["hand_radius_m"], r)
    predictor.config = cfg
    return predictor
