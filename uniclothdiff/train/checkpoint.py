"""Pickle-free persistence for training: weights, optimizer and RNG state, checkpoints.

Tensors go to safetensors files and everything else to JSON, so nothing is ever
unpickled from disk (``torch.load`` is not used).  Every writer is atomic: files are
written under a temporary name and renamed into place; a checkpoint is a folder that
is built next to the old one and swapped in by rename.  Readers raise
``CheckpointError`` with a one-line message naming the file at fault.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any, Mapping

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

WEIGHTS_FORMAT = "uniclothdiff-weights/1"
TRAIN_FORMAT = "uniclothdiff-train/1"
CHECKPOINT_DIR = "checkpoint"
CHECKPOINT_FILES = ("model.safetensors", "ema.safetensors", "optimizer.safetensors",
                    "rng.safetensors", "state.json")
# The EMA weights of the best validation so far, when the loop selects a checkpoint (train(select=...)).
BEST_FILE = "best.safetensors"
STATS_PREFIX = "stats."
# Flags that describe how the optimizer runs, not what it learned: the current
# process's choice (fused on CUDA, foreach on CPU) wins over the saved one.
_IMPL_KEYS = ("foreach", "fused", "capturable", "differentiable")


class CheckpointError(RuntimeError):
    """A weights/checkpoint file is missing, corrupt or does not fit the model."""


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """Return the plain module under DistributedDataParallel/DataParallel/torch.compile."""
    while True:
        if isinstance(model, (torch.nn.parallel.DistributedDataParallel, torch.nn.DataParallel)):
            model = model.module
        elif hasattr(model, "_orig_mod") and isinstance(model._orig_mod, torch.nn.Module):
            model = model._orig_mod
        else:
            return model


# ----------------------------------------------------------------------------- files

def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _cpu_tensors(tensors: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    # safetensors refuses tensors that share storage (tied weights, views): clone repeats.
    out, seen = {}, set()
    for key, value in tensors.items():
        t = value.detach().to("cpu").contiguous()
        ptr = t.untyped_storage().data_ptr()
        if t.numel() and ptr in seen:
            t = t.clone()
        seen.add(t.untyped_storage().data_ptr())
        out[key] = t
    return out


def write_tensors(tensors: Mapping[str, torch.Tensor], path: Path) -> None:
    """Write tensors to a safetensors file (not atomic on its own; callers rename)."""
    save_file(_cpu_tensors(tensors), str(path))
    _fsync(path)


def read_tensors(path: Path) -> dict[str, torch.Tensor]:
    """Read a safetensors file to CPU, with a one-line error if missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"missing file {path}")
    try:
        return load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"corrupt safetensors file {path}: {' '.join(str(exc).split())}") from None


def write_json(obj: Any, path: Path) -> None:
    """Write JSON and fsync it (NaN is allowed so a diverged loss can still be recorded)."""
    path.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    _fsync(path)


def read_json(path: Path) -> Any:
    """Read JSON with a one-line error if missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"missing file {path}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"corrupt JSON file {path}: {exc}") from None


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _names(keys, limit: int = 5) -> str:
    keys = sorted(keys)
    shown = ", ".join(keys[:limit])
    return shown + (f" (+{len(keys) - limit} more)" if len(keys) > limit else "")


def load_state_strict(module: torch.nn.Module, state: Mapping[str, torch.Tensor], source: Path) -> None:
    """load_state_dict with a one-line error for missing/unexpected keys or wrong shapes."""
    own = module.state_dict()
    missing, unexpected = own.keys() - state.keys(), state.keys() - own.keys()
    if missing or unexpected:
        parts = ([f"missing keys {_names(missing)}"] if missing else []) + (
            [f"unexpected keys {_names(unexpected)}"] if unexpected else [])
        raise CheckpointError(f"{source} does not fit {type(module).__name__}: {'; '.join(parts)}")
    for key, value in state.items():
        if tuple(own[key].shape) != tuple(value.shape):
            raise CheckpointError(f"{source} does not fit {type(module).__name__}: '{key}' has shape "
                                  f"{tuple(value.shape)} in the file but {tuple(own[key].shape)} in the model")
    module.load_state_dict(state)


# ----------------------------------------------------------------------------- weights

def save_weights(model: torch.nn.Module, path_prefix, config: dict,
                 extra_tensors: Mapping[str, torch.Tensor] | None = None) -> None:
    """Atomically write <prefix>.safetensors (weights + stats.*) and <prefix>.json (config)."""
    prefix = Path(path_prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    state = dict(unwrap(model).state_dict())
    extra = dict(extra_tensors or {})
    clash = [k for k in extra if STATS_PREFIX + k in state]
    if clash:
        raise ValueError(f"extra tensor names collide with model keys: "
                         f"{_names(STATS_PREFIX + k for k in clash)}")
    tensors = {**state, **{STATS_PREFIX + k: v for k, v in extra.items()}}
    st_path, js_path = Path(f"{prefix}.safetensors"), Path(f"{prefix}.json")
    st_tmp, js_tmp = (Path(f"{p}.tmp-{os.getpid()}") for p in (st_path, js_path))
    try:
        write_tensors(tensors, st_tmp)
        meta = {"format": WEIGHTS_FORMAT, "config": config, "model": type(unwrap(model)).__name__,
                "stats": sorted(extra), "sha256": _sha256(st_tmp)}
        write_json(meta, js_tmp)  # raises TypeError early if config is not JSON-serialisable
        # The JSON names the safetensors' hash, so a reader between the renames gets a clear error.
        os.replace(st_tmp, st_path)
        os.replace(js_tmp, js_path)
    finally:
        for tmp in (st_tmp, js_tmp):
            tmp.unlink(missing_ok=True)


def load_weights(model: torch.nn.Module | None, path_prefix, *,
                 config_only: bool = False) -> tuple[dict, dict[str, torch.Tensor]]:
    """Load <prefix>.safetensors into model (strict); return (config, extra tensors).

    With config_only=True only <prefix>.json is read (model may be None) and the tensors
    are {}: enough to rebuild the network before loading its weights.
    """
    prefix = Path(path_prefix)
    st_path, js_path = Path(f"{prefix}.safetensors"), Path(f"{prefix}.json")
    for path in (js_path,) if config_only else (js_path, st_path):
        if not path.is_file():
            raise CheckpointError(f"missing file {path} (save_weights writes {prefix}.safetensors "
                                  f"and {prefix}.json)")
    meta = read_json(js_path)
    if not isinstance(meta, dict) or meta.get("format") != WEIGHTS_FORMAT:
        raise CheckpointError(f"{js_path} is not a {WEIGHTS_FORMAT} file")
    if config_only:
        return meta["config"], {}
    if model is None:
        raise ValueError("load_weights needs a model unless config_only=True")
    config, state, extra = _read_weights(meta, st_path, js_path)
    load_state_strict(unwrap(model), state, st_path)
    return config, extra


def load_stats(path_prefix) -> dict[str, torch.Tensor]:
    """The extra tensors (normalisation statistics) saved beside a model's weights, hash-checked."""
    prefix = Path(path_prefix)
    config, _ = load_weights(None, prefix, config_only=True)
    st_path, js_path = Path(f"{prefix}.safetensors"), Path(f"{prefix}.json")
    if not st_path.is_file():
        raise CheckpointError(f"missing file {st_path}")
    return _read_weights(read_json(js_path), st_path, js_path)[2]


def _read_weights(meta: dict, st_path: Path, js_path: Path):
    if _sha256(st_path) != meta.get("sha256"):
        raise CheckpointError(f"{st_path} does not match {js_path} (sha256 differs: file modified, "
                              f"truncated or from another save)")
    tensors = read_tensors(st_path)
    stats = {STATS_PREFIX + name for name in meta.get("stats", [])}
    extra = {k[len(STATS_PREFIX):]: v for k, v in tensors.items() if k in stats}
    state = {k: v for k, v in tensors.items() if k not in stats}
    return meta["config"], state, extra


# ----------------------------------------------------------------------------- optimizer / RNG

def optimizer_to_tensors(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """Split optimizer.state_dict() into flat tensors ('state.<i>.<name>') and JSON metadata."""
    sd = optimizer.state_dict()
    tensors, scalars = {}, {}
    for index, entry in sd["state"].items():
        for name, value in entry.items():
            key = f"{index}.{name}"
            if isinstance(value, torch.Tensor):
                tensors[f"state.{key}"] = value
            else:
                scalars[key] = value
    groups = [{k: (list(v) if isinstance(v, tuple) else v) for k, v in g.items()} for g in sd["param_groups"]]
    return tensors, {"param_groups": groups, "scalars": scalars}


def optimizer_from_tensors(optimizer: torch.optim.Optimizer, tensors: Mapping[str, torch.Tensor],
                           meta: dict, source: Path) -> None:
    """Inverse of optimizer_to_tensors; checks the parameter layout matches."""
    current = optimizer.state_dict()["param_groups"]
    saved = meta["param_groups"]
    if [len(g["params"]) for g in saved] != [len(g["params"]) for g in current]:
        raise CheckpointError(f"{source} does not fit the optimizer: parameter groups "
                              f"{[len(g['params']) for g in saved]} vs {[len(g['params']) for g in current]}")
    groups = []
    for old, new in zip(saved, current):
        group = {k: (tuple(v) if k == "betas" else v) for k, v in old.items()}
        group.update({k: new[k] for k in _IMPL_KEYS if k in new})
        groups.append(group)
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        _, index, name = key.split(".", 2)
        state.setdefault(int(index), {})[name] = value
    for key, value in meta["scalars"].items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": groups})


def rng_tensors() -> dict[str, torch.Tensor]:
    """The process's torch RNG states (CPU, and each CUDA device once CUDA is initialised)."""
    states = {"cpu": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        for i, s in enumerate(torch.cuda.get_rng_state_all()):
            states[f"cuda.{i}"] = s
    return states


def restore_rng(states: Mapping[str, torch.Tensor]) -> None:
    """Inverse of rng_tensors (CUDA states only where the device exists)."""
    torch.set_rng_state(states["cpu"])
    if torch.cuda.is_available():
        for key, s in states.items():
            if key.startswith("cuda.") and int(key[5:]) < torch.cuda.device_count():
                torch.cuda.set_rng_state(s, int(key[5:]))


# ----------------------------------------------------------------------------- checkpoints

def _complete(folder: Path) -> bool:
    return folder.is_dir() and all((folder / f).is_file() for f in CHECKPOINT_FILES)


def find_checkpoint(out_dir) -> Path | None:
    """The complete checkpoint folder in out_dir (None if there is none), recovering a cut swap."""
    final, old = Path(out_dir) / CHECKPOINT_DIR, Path(out_dir) / f".{CHECKPOINT_DIR}.old"
    for folder in (final, old):
        if _complete(folder):
            return folder
    if final.exists():  # our writer never leaves one behind, so someone removed files: don't restart silently
        missing = [f for f in CHECKPOINT_FILES if not (final / f).is_file()]
        raise CheckpointError(f"incomplete checkpoint {final} (missing {', '.join(missing)}); "
                              f"delete it to start afresh")
    return None


def write_checkpoint(out_dir, files: Mapping[str, Any]) -> Path:
    """Atomically replace out_dir/checkpoint/ with files (tensor dicts -> .safetensors, else JSON)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final, old = out_dir / CHECKPOINT_DIR, out_dir / f".{CHECKPOINT_DIR}.old"
    tmp = out_dir / f".{CHECKPOINT_DIR}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        # state.json last: a folder is only trusted once every file is in it.
        for name in sorted(files, key=lambda n: n.endswith(".json")):
            if name.endswith(".safetensors"):
                write_tensors(files[name], tmp / name)
            else:
                write_json(files[name], tmp / name)
        # A non-empty folder cannot be renamed over, so the old one steps aside first;
        # find_checkpoint falls back to it if we die between the two renames.
        if final.exists():
            shutil.rmtree(old, ignore_errors=True)
            os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
        _fsync(out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def remove_stale(out_dir) -> None:
    """Delete temporary folders left by a writer that was killed mid-checkpoint."""
    for tmp in Path(out_dir).glob(f".{CHECKPOINT_DIR}.tmp-*"):
        shutil.rmtree(tmp, ignore_errors=True)


def save_training(out_dir, *, model: torch.nn.Module, ema: torch.nn.Module, optimizer: torch.optim.Optimizer,
                  scheduler, state: dict, best: Mapping[str, torch.Tensor] | None = None) -> Path:
    """Atomically write out_dir/checkpoint/: weights, EMA, optimizer, RNG and state.json; with best, also
    the best validation's EMA weights (BEST_FILE)."""
    opt_tensors, opt_meta = optimizer_to_tensors(optimizer)
    return write_checkpoint(out_dir, {
        "model.safetensors": model.state_dict(),
        "ema.safetensors": ema.state_dict(),
        "optimizer.safetensors": opt_tensors,
        "rng.safetensors": rng_tensors(),
        **({BEST_FILE: best} if best is not None else {}),
        "state.json": {"format": TRAIN_FORMAT, **state, "scheduler": scheduler.state_dict(),
                       "optimizer": opt_meta},
    })


def read_training_state(folder: Path) -> dict:
    """state.json of a checkpoint folder, checked for its format."""
    state = read_json(folder / "state.json")
    if not isinstance(state, dict) or state.get("format") != TRAIN_FORMAT:
        raise CheckpointError(f"{folder / 'state.json'} is not a {TRAIN_FORMAT} file")
    return state


def load_training(folder: Path, state: dict, *, model: torch.nn.Module, ema: torch.nn.Module,
                  optimizer: torch.optim.Optimizer, scheduler) -> None:
    """Restore what save_training wrote into freshly built objects (and the RNG)."""
    for module, name in ((model, "model.safetensors"), (ema, "ema.safetensors")):
        load_state_strict(module, read_tensors(folder / name), folder / name)
    optimizer_from_tensors(optimizer, read_tensors(folder / "optimizer.safetensors"), state["optimizer"],
                           folder / "optimizer.safetensors")
    scheduler.load_state_dict(state["scheduler"])
    restore_rng(read_tensors(folder / "rng.safetensors"))


def read_best(folder: Path, state: dict) -> dict[str, torch.Tensor] | None:
    """The best validation's EMA weights a checkpoint holds (None if its run selected none yet)."""
    if not state.get("best"):
        return None
    if not (folder / BEST_FILE).is_file():
        raise CheckpointError(f"{folder} records a best step ({state['best']['step']}) but has no {BEST_FILE}; "
                              f"delete the checkpoint to start afresh")
    return read_tensors(folder / BEST_FILE)


def code_fingerprint() -> str:
    """sha256 of the package's source: a checkpoint written by other code is never resumed."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]  # the uniclothdiff package
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()
