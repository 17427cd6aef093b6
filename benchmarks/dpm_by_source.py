"""Where the DPM's error lies on its validation split, by the kind of state: settled perception states,
mid-manipulation frames of the validation episodes (fuse.manipulation_frames) and the first frames of the
validation episodes (the perceived histories' frames), with the test episodes' first frames beside them.

Compares the study's diffusion DPM with the one a given earlier commit trained (read from the DVC cache by
that commit's dvc.lock), on the same observations of the current fuse output: per-vertex MSE (mm²) of one
sample, mean over items. Validation only chooses settings (docs/decisions.md#manipulation-frames); the test
column is for reading, never for choosing. Read-only: run in a study checkout whose DVC cache holds both:

    python benchmarks/dpm_by_source.py --old-rev 56f13dd [--params params.yaml] [--garment cloth]
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import yaml

from uniclothdiff.assets import load_template
from uniclothdiff.config import load_params
from uniclothdiff.data.datasets import split_train_val
from uniclothdiff.data.npz import read_manifest
from uniclothdiff.data.observations import read_observations
from uniclothdiff.models.predictors import estimates
from uniclothdiff.train.saved import load_predictor


def cached_folder(rev: str, stage: str, out: str, dst: Path) -> Path:
    """A directory output of `stage` as commit `rev`'s dvc.lock names it, copied out of the local DVC cache."""
    lock = yaml.safe_load(subprocess.check_output(["git", "show", f"{rev}:dvc.lock"]))
    md5 = next(o["md5"] for o in lock["stages"][stage]["outs"] if o["path"] == out)
    cache = Path(".dvc/cache/files/md5")
    dst.mkdir(parents=True, exist_ok=True)
    for entry in json.loads((cache / md5[:2] / md5[2:]).read_text()):
        shutil.copy(cache / entry["md5"][:2] / entry["md5"][2:], dst / entry["relpath"])
    return dst


def groups(fuse_dir: Path, val_fraction: float) -> dict:
    """The validation split's observations by kind, and the test episodes' first frames."""
    obs = list(read_observations(fuse_dir))
    states = [o for o in obs if o.source == "perception" and o.split == "train"]
    _, state_val = split_train_val([o.index for o in states], val_fraction)
    _, ep_val = split_train_val(read_manifest(fuse_dir, verify=False).get("train_episodes", []), val_fraction)
    return {"perception states": [o for o in states if o.index in state_val],
            "mid-manipulation (val episodes)": [o for o in obs if o.source == "manipulation" and o.index in ep_val],
            "first frames (val episodes)": [o for o in obs if o.source == "episode" and o.index in ep_val],
            "first frames (test episodes)": [o for o in obs if o.source == "episode" and o.split == "test"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-rev", required=True, help="the commit whose diffusion DPM to compare against")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--garment", action="append", help="default: every garment of params")
    args = ap.parse_args()
    p = load_params(args.params)
    with tempfile.TemporaryDirectory() as tmp:
        for g in args.garment or p.garments:
            template = load_template(Path("data/assets") / f"{g}.npz")
            kinds = groups(Path("data/fuse") / g, p.dpm.val_fraction)
            models = {args.old_rev: cached_folder(args.old_rev, f"train_dpm@{g}-diffusion", f"models/dpm/{g}-diffusion",
                                                  Path(tmp) / g),
                      "this checkout": Path("models/dpm") / f"{g}-diffusion"}
            for name, folder in models.items():
                dpm = load_predictor(folder, template)
                cells = []
                for label, items in kinds.items():
                    if not items:
                        cells.append(f"{label}: none")
                        continue
                    est = estimates(dpm, np.stack([o.points for o in items]), samples=1, seed=p.seed)[0]
                    err = np.mean(np.sum((est - np.stack([o.positions for o in items])) ** 2, -1), -1) * 1e6
                    cells.append(f"{label} ({len(items)}): {err.mean():.0f}")
                print(f"{g}, DPM of {name}: " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
