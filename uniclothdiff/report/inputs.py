"""Everything the report reads, from the other stages' outputs only.

A missing file is a FileNotFoundError whose one line names the file and the stage that writes it.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .. import model_folders
from ..data.npz import read_npz


def require(path: Path, stage: str) -> Path:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: missing (run `dvc repro {stage}` first)")
    return path


def read_json(path: Path, stage: str):
    return json.loads(require(path, stage).read_text())


def read_csv(path: Path, stage: str) -> pd.DataFrame:
    return pd.read_csv(require(path, stage))


@dataclass
class GarmentResults:
    """One garment's evaluate and plan outputs, its template and its data manifests."""

    name: str
    template: object
    perception: dict
    dynamics: dict  # dynamics_gt | dynamics_perceived -> table
    curves: dict  # dynamics_gt | dynamics_perceived -> per-step DataFrame
    examples: dict
    plan: dict
    plan_trials: list
    plan_emd_mean: pd.DataFrame
    plan_threshold: pd.DataFrame
    plan_example: dict
    simulate_manifest: dict
    fuse_manifest: dict
    training: dict  # model folder name (e.g. train_dpm-cloth-diffusion) -> its metrics


# Each train stage's metrics file is named after its model folder KIND/NAME: train_KIND-NAME, written by the
# stage train_KIND@NAME (dpm/{g}-diffusion -> train_dpm-{g}-diffusion, by train_dpm@{g}-diffusion).
TRAINED = tuple(folder.split("/") for folder in (*model_folders.PERCEPTION.values(), *model_folders.DYNAMICS.values()))


def load_garment(g: str, reports: Path, data: Path) -> GarmentResults:
    """Read one garment's results; reports and data are the project's reports/ and data/ folders."""
    from ..assets import load_template

    m, p = Path(reports) / "metrics" / g, Path(reports) / "plots" / g
    ev, pl = f"evaluate@{g}", f"plan@{g}"
    training = {}
    for kind, folder in TRAINED:
        name = folder.format(g=g)
        training[f"train_{kind}-{name}"] = read_json(Path(reports) / "metrics" / f"train_{kind}-{name}.json",
                                                     f"train_{kind}@{name}")
    return GarmentResults(
        name=g,
        template=load_template(require(Path(data) / "assets" / f"{g}.npz", "assets")),
        perception=read_json(m / "perception.json", ev),
        dynamics={k: read_json(m / f"{k}.json", ev) for k in ("dynamics_gt", "dynamics_perceived")},
        curves={k: read_csv(p / f"{k}.csv", ev) for k in ("dynamics_gt", "dynamics_perceived")},
        examples=read_npz(require(p / "examples.npz", ev)),
        plan=read_json(m / "plan.json", pl),
        plan_trials=read_json(p / "plan_trials.json", pl),
        plan_emd_mean=read_csv(p / "plan_emd_mean.csv", pl),
        plan_threshold=read_csv(p / "plan_threshold.csv", pl),
        plan_example=read_npz(require(p / "plan_example.npz", pl)),
        simulate_manifest=read_json(Path(data) / "simulate" / g / "manifest.json", f"simulate@{g}"),
        fuse_manifest=read_json(Path(data) / "fuse" / g / "manifest.json", f"fuse@{g}"),
        training=training,
    )
