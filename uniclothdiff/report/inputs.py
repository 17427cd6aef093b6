"""Everything the report reads, from the other stages' outputs only.

A missing file is a FileNotFoundError whose one line names the file and the stage that writes it.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..data.npz import read_npz
from ..registry import ModelRef, models_of, stage_name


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
    edge_ratios: pd.DataFrame  # ratio_lo, ratio_hi, then each method's edge count per bin (edge_ratios.csv)
    examples: dict
    plan: dict
    plan_trials: list
    plan_emd_mean: pd.DataFrame
    plan_threshold: pd.DataFrame
    plan_example: dict
    simulate_manifest: dict
    fuse_manifest: dict
    training: dict[ModelRef, dict]  # every trained model of the garment -> its train stage's metrics


def read_training(g: str, reports: Path) -> dict[ModelRef, dict]:
    """The metrics of every train stage of garment g (a missing file names its stage)."""
    return {ref: read_json(ref.metrics_path(reports), ref.stage) for ref in models_of(g)}


def load_garment(g: str, reports: Path, data: Path) -> GarmentResults:
    """Read one garment's results; reports and data are the project's reports/ and data/ folders."""
    from ..assets import load_template

    m, p = Path(reports) / "metrics" / g, Path(reports) / "plots" / g
    ev, pl = stage_name("evaluate", g), stage_name("plan", g)
    training = read_training(g, reports)
    return GarmentResults(
        name=g,
        template=load_template(require(Path(data) / "assets" / f"{g}.npz", "assets")),
        perception=read_json(m / "perception.json", ev),
        dynamics={k: read_json(m / f"{k}.json", ev) for k in ("dynamics_gt", "dynamics_perceived")},
        curves={k: read_csv(p / f"{k}.csv", ev) for k in ("dynamics_gt", "dynamics_perceived")},
        edge_ratios=read_csv(p / "edge_ratios.csv", ev),
        examples=read_npz(require(p / "examples.npz", ev)),
        plan=read_json(m / "plan.json", pl),
        plan_trials=read_json(p / "plan_trials.json", pl),
        plan_emd_mean=read_csv(p / "plan_emd_mean.csv", pl),
        plan_threshold=read_csv(p / "plan_threshold.csv", pl),
        plan_example=read_npz(require(p / "plan_example.npz", pl)),
        simulate_manifest=read_json(Path(data) / "simulate" / g / "manifest.json", stage_name("simulate", g)),
        fuse_manifest=read_json(Path(data) / "fuse" / g / "manifest.json", stage_name("fuse", g)),
        training=training,
    )
