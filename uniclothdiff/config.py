"""Typed schema of params.yaml, assembled from the sections each subpackage declares beside its code
(assets/config.py, sim/config.py, perception/config.py, kinds/config.py for the model kinds of the
registry, train/config.py, data/config.py, evaluation/config.py, planning/config.py, serve/config.py),
plus the study-wide keys seed, garments, train_subset and compute.

Every stage validates the whole file before doing anything. A bad key, type or range
raises ConfigError with one line naming the key, the value and what is allowed.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import yaml
from pydantic import Field, ValidationError, create_model, model_validator

from .assets.config import GARMENT_KINDS, AssetsParams, MeshSpec, ShirtSpec, SquareSpec  # noqa: F401
from .data.config import AugmentParams, DynamicsPriorParams  # noqa: F401
from .evaluation.config import EvaluateParams
from .kinds import config as kind_sections
from .kinds.config import DDMParams, DPMParams, GNNParams, TemplateFitParams  # noqa: F401
from .models.config import DiffusionParams, NetParams, RegressionParams  # noqa: F401
from .perception.config import FuseParams
from .planning.config import PlanParams
from .registry import KINDS
from .section import ConfigError, Section  # noqa: F401
from .serve.config import DeployParams
from .sim.config import SimulateParams
from .train.config import TrainingParams


class ComputeParams(Section):
    workers: int = Field(..., ge=1, le=256, description="local worker processes for fan-out")
    dask_address: str | None = Field(..., description="Dask scheduler address (tcp://host:port); local if null")
    retries: int = Field(..., ge=0, le=10)


class StudyParams(Section):
    """The sections of params.yaml other than the model kinds' (Params adds one per registry kind)."""

    seed: int = Field(..., ge=0, le=2**31 - 1)
    garments: list[str] = Field(..., min_length=1)
    train_subset: float = Field(..., gt=0.0, le=1.0, description="share of the training episodes and perception "
                                "states every model trains on (the first by index; the data-scaling study, "
                                "scripts/scaling); validation and held-out sets do not change")
    compute: ComputeParams
    training: TrainingParams
    assets: AssetsParams
    simulate: SimulateParams
    fuse: FuseParams
    dynamics_prior: DynamicsPriorParams
    evaluate: EvaluateParams
    plan: PlanParams
    deploy: DeployParams

    @model_validator(mode="after")
    def _garments_have_specs(self):
        for g in self.garments:
            if g not in self.assets.specs:
                raise ValueError(f"garment {g!r} has no entry in assets.specs (known: {sorted(self.assets.specs)})")
        if len(set(self.garments)) != len(self.garments):
            raise ValueError(f"garments = {self.garments} lists a garment twice")
        return self

    @model_validator(mode="after")
    def _one_episode_split(self):
        # Mid-manipulation frames of the training episodes train the perception models; every model splits
        # those episodes into training and validation by its own val_fraction, so the fractions must agree,
        # or a dynamics model's validation episode would have trained the DPM that estimates its histories.
        counts = {g: self.fuse.manipulation_frames_of(g) for g in self.garments}  # a dict names every garment
        if any(counts.values()):
            fractions = {kind: getattr(self, kind).val_fraction for kind in KINDS}
            if len(set(fractions.values())) > 1:
                held = ", ".join(f"{k}.val_fraction = {v}" for k, v in fractions.items())
                raise ValueError(f"fuse.manipulation_frames = {self.fuse.manipulation_frames} needs one val_fraction "
                                 f"for every model ({held}); set them equal or fuse.manipulation_frames: 0")
        return self

    @model_validator(mode="after")
    def _training_block_used(self):
        # `dvc exp run -S training.lr=...` rewrites params.yaml with every merged key written out, so the
        # new value would reach no model: a shared value that no model section holds is refused.
        trained = tuple(KINDS)
        for key in TrainingParams.model_fields:
            value = getattr(self.training, key)
            if all(getattr(getattr(self, kind), key) != value for kind in trained):
                held = ", ".join(f"{kind}.{key} = {getattr(getattr(self, kind), key)!r}" for kind in trained)
                raise ValueError(f"training.{key} = {value!r} is used by no model ({held}); set the models' own "
                                 f"keys (dvc exp run -S ddm.{key}=...)")
        return self


@lru_cache(maxsize=None)
def _schema(kinds: tuple[tuple[str, str], ...]) -> type[StudyParams]:
    """The whole file's schema: StudyParams plus a section per model kind, named as the kind."""
    return create_model("Params", __base__=StudyParams,
                        **{name: (getattr(kind_sections, section), ...) for name, section in kinds})


def params_schema() -> type[StudyParams]:
    """The schema of params.yaml for the kinds of the registry (registry.KINDS)."""
    return _schema(tuple((k.name, k.section) for k in KINDS.values()))


Params = params_schema()


def _format(err: ValidationError, source: str) -> str:
    e = err.errors()[0]
    # Pydantic puts the discriminator tag of a union member into the location; it is not a key.
    parts = [str(p) for p in e["loc"]]
    loc = ".".join(p for k, p in enumerate(parts) if not (p in GARMENT_KINDS and k < len(parts) - 1))
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        msg = "unknown key"
    if e["type"] == "missing":
        return f"{source}: {loc}: required key is missing"
    value = e.get("input")
    shown = repr(value) if not isinstance(value, dict) else "{...}"
    if len(shown) > 60:
        shown = shown[:57] + "..."
    where = f"{loc} = {shown}" if loc else shown
    return f"{source}: {where}: {msg}"


def parse_params(data: dict, source: str = "params") -> Params:
    """Validate a params mapping; raises ConfigError with a one-line message."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping of sections, got {type(data).__name__}")
    try:
        return params_schema().model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format(err, source)) from None


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and validate a params.yaml file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except yaml.YAMLError as err:
        line = getattr(getattr(err, "problem_mark", None), "line", None)
        raise ConfigError(f"{path}: not valid YAML" + (f" (line {line + 1})" if line is not None else "")) from None
    return parse_params(data, str(path))
