"""The model registry: every kind of trained model, and one name (ModelRef) for each trained model.

A model is named by its kind, garment and variant; everything else is derived here, once: its folder
under models/, its train stage in dvc.yaml, its metrics file, its checkpoint folder and its role in the
study's tables. Train, evaluate, plan, deploy, report and the CLI's input checks all use these names;
none assembles or parses a stage name or folder itself, so any garment name works (`long-sleeve`
included). This module imports only the standard library (the serving path loads it).

Each kind lives in one module (`Kind.module`, uniclothdiff/kinds/<name>.py): how its network is sized
and built, how it is wrapped for training and inference, which data it trains on. Its params section is
a class of uniclothdiff/kinds/config.py (`Kind.section`; config.py puts it under the kind's name).
Training, saved models, evaluation, planning, the bundle and the CLI find them here: adding a kind is
its module, one line in KINDS and its section in params.yaml. kind_module imports a kind's module on
use, so a train stage loads its own kind only (dvc.yaml: train_dpm does not depend on the GNN).

Names (garment G, variant V; `train_dpm@G-V` is the DVC matrix stage, `train_gnn@G` a foreach stage):

    kind           params       reads         variants              folder              stage
    dpm            dpm          fuse@G        diffusion, regression  dpm/G-V             train_dpm@G-V
    ddm            ddm          simulate@G    diffusion, regression  ddm/G-V             train_ddm@G-V
    gnn            gnn          simulate@G    -                      gnn/G               train_gnn@G
    template_fit   template_fit fuse@G        -                      template_fit/G      train_template_fit@G

Roles (the rows of the paper's tables): the diffusion model of a kind, and the GNN and the template fit,
are named by their kind; the regression variant of the DPM or DDM is the `transformer` (the paper's
"w/o diffusion" ablation).
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

VARIANTS = ("diffusion", "regression")
TRANSFORMER = "transformer"  # the role of a DPM's or DDM's regression variant


@dataclass(frozen=True)
class Kind:
    """One kind of trained model."""

    name: str
    section: str  # its params section's class in kinds/config.py
    input_stage: str  # the stage whose output per garment it trains on
    perception: bool  # fused cloud -> mesh (PerceptionStats, perception pairs); else history + actions -> meshes
    title: str  # what it is, in the paper's words (the CLI's help)
    variants: tuple[str, ...] = ()  # empty: one model per garment (it trains a regression objective)
    module: str = ""  # its module; default uniclothdiff.kinds.<name>

    @property
    def params(self) -> str:
        """Its section of params.yaml."""
        return self.name

    @property
    def module_name(self) -> str:
        return self.module or f"{__package__}.kinds.{self.name}"

    @property
    def train_variants(self) -> tuple[str, ...]:
        """The objectives its train stages run: its variants, or the regression objective alone."""
        return self.variants or ("regression",)


KINDS = {k.name: k for k in (
    Kind("dpm", "DPMParams", "fuse", True, "the Diffusion Perception Model (or its regression ablation)", VARIANTS),
    Kind("ddm", "DDMParams", "simulate", False, "the Diffusion Dynamics Model (or its regression ablation)", VARIANTS),
    Kind("gnn", "GNNParams", "simulate", False, "the particle-GNN dynamics baseline"),
    Kind("template_fit", "TemplateFitParams", "fuse", True, "the template-fit (TRTM-style) perception baseline"),
)}


def kind_module(kind: str):
    """The module of a model kind (imported on first use): sizes, network, predictor, training data."""
    if kind not in KINDS:
        raise ValueError(f"model kind {kind!r} is not one of {tuple(KINDS)}")
    return importlib.import_module(KINDS[kind].module_name)


def _role(kind: str, variant: str | None) -> str:
    return TRANSFORMER if variant == "regression" else kind


def _roles(perception: bool) -> tuple[str, ...]:
    return tuple(_role(k, v) for k, rec in KINDS.items() if rec.perception == perception
                 for v in rec.variants or (None,))


PERCEPTION_ROLES = _roles(True)  # dpm, transformer, template_fit: Table 1's methods
DYNAMICS_ROLES = _roles(False)  # ddm, transformer, gnn: Tables 4 and 5's learned methods
DEPLOYED = ("dpm", "ddm")  # the kinds the robot bundle carries (each its diffusion variant), by folder name


def stage_name(stage: str, item: str) -> str:
    """The name DVC gives one item of a foreach / matrix stage: `evaluate@cloth`, `train_dpm@cloth-diffusion`."""
    return f"{stage}@{item}"


@dataclass(frozen=True)
class ModelRef:
    """One trained model: kind, garment and variant (None for a kind without variants)."""

    kind: str
    garment: str
    variant: str | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"model kind {self.kind!r} is not one of {tuple(KINDS)}")
        allowed = KINDS[self.kind].variants
        if (self.variant is None) != (not allowed) or (self.variant is not None and self.variant not in allowed):
            raise ValueError(f"{self.kind} model of {self.garment!r}: variant {self.variant!r} (allowed: "
                             f"{', '.join(allowed) if allowed else 'none'})")

    @property
    def record(self) -> Kind:
        return KINDS[self.kind]

    @property
    def item(self) -> str:
        """The stage's foreach / matrix item: `G-V` (matrix keys garment, variant, in that order) or `G`."""
        return f"{self.garment}-{self.variant}" if self.variant else self.garment

    @property
    def folder(self) -> str:
        """Where the train stage writes it, under models/: `dpm/cloth-diffusion`."""
        return f"{self.kind}/{self.item}"

    @property
    def stage(self) -> str:
        """Its train stage in dvc.yaml: `train_dpm@cloth-diffusion`."""
        return stage_name(f"train_{self.kind}", self.item)

    @property
    def input_stage(self) -> str:
        """The stage whose output it trains on: `fuse@cloth`."""
        return stage_name(self.record.input_stage, self.garment)

    @property
    def file_stem(self) -> str:
        """The stem of its metrics, dvclive and timing files: `train_dpm-cloth-diffusion`."""
        return f"train_{self.kind}-{self.item}"

    def metrics_path(self, reports: Path | str = "reports") -> Path:
        """Its train stage's metrics JSON: reports/metrics/train_dpm-cloth-diffusion.json."""
        return Path(reports) / "metrics" / f"{self.file_stem}.json"

    @property
    def checkpoint_name(self) -> str:
        """Its folder under .checkpoints/: `dpm-cloth-diffusion`."""
        return f"{self.kind}-{self.item}"

    @property
    def role(self) -> str:
        """Its row in the study's tables: the kind, or `transformer` for a regression DPM / DDM."""
        return _role(self.kind, self.variant)


def models_of(garment: str) -> tuple[ModelRef, ...]:
    """Every trained model of a garment (one per train stage), in dvc.yaml's order."""
    return tuple(ModelRef(k, garment, v) for k, rec in KINDS.items() for v in (rec.variants or (None,)))


def _by_role(garment: str, perception: bool, roles) -> dict[str, ModelRef]:
    refs = {r.role: r for r in models_of(garment) if r.record.perception == perception}
    return {role: refs[role] for role in (roles or refs)}


def perception_models(garment: str, roles=None) -> dict[str, ModelRef]:
    """role -> model of every perception method (Table 1): dpm, transformer, template_fit (or those in roles)."""
    return _by_role(garment, True, roles)


def dynamics_models(garment: str, roles=None) -> dict[str, ModelRef]:
    """role -> model of every learned dynamics method (Tables 4, 5): ddm, transformer, gnn (or those in roles)."""
    return _by_role(garment, False, roles)


def deployed_models(garment: str) -> dict[str, ModelRef]:
    """The models the robot bundle carries, by their folder name in it: the diffusion DPM and DDM."""
    return {k: ModelRef(k, garment, "diffusion") for k in DEPLOYED}
