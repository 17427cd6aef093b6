"""The model registry names every trained model exactly as dvc.yaml does, for any garment name."""
import shutil
from pathlib import Path

import pytest
import yaml
from dvc.repo import Repo

from uniclothdiff.registry import (DYNAMICS_ROLES, KINDS, PERCEPTION_ROLES, ModelRef, deployed_models,
                                   dynamics_models, models_of, perception_models, stage_name)

ROOT = Path(__file__).resolve().parents[1]


def test_a_model_ref_names_its_folder_stage_and_files():
    r = ModelRef("dpm", "long-sleeve", "regression")
    assert r.folder == "dpm/long-sleeve-regression" and r.stage == "train_dpm@long-sleeve-regression"
    assert r.metrics_path() == Path("reports/metrics/train_dpm-long-sleeve-regression.json")
    assert r.checkpoint_name == "dpm-long-sleeve-regression" and r.input_stage == "fuse@long-sleeve"
    assert r.role == "transformer" and r.record.params == "dpm"
    g = ModelRef("template_fit", "long-sleeve")
    assert (g.folder, g.stage, g.role, g.input_stage) == ("template_fit/long-sleeve", "train_template_fit@long-sleeve",
                                                          "template_fit", "fuse@long-sleeve")
    assert ModelRef("gnn", "cloth").input_stage == "simulate@cloth" and stage_name("plan", "a-b") == "plan@a-b"


@pytest.mark.parametrize("kind, variant", [("dpm", None), ("gnn", "diffusion"), ("ddm", "ema"), ("vae", None)])
def test_a_model_ref_refuses_a_kind_or_variant_that_does_not_exist(kind, variant):
    with pytest.raises(ValueError, match="kind|variant"):
        ModelRef(kind, "cloth", variant)


def test_roles_name_the_tables_rows():
    assert PERCEPTION_ROLES == ("dpm", "transformer", "template_fit")
    assert DYNAMICS_ROLES == ("ddm", "transformer", "gnn")
    per, dyn = perception_models("cloth"), dynamics_models("cloth")
    assert {k: r.folder for k, r in per.items()} == {
        "dpm": "dpm/cloth-diffusion", "transformer": "dpm/cloth-regression", "template_fit": "template_fit/cloth"}
    assert {k: r.folder for k, r in dyn.items()} == {
        "ddm": "ddm/cloth-diffusion", "transformer": "ddm/cloth-regression", "gnn": "gnn/cloth"}
    assert list(perception_models("cloth", ("transformer",))) == ["transformer"]
    assert {k: r.folder for k, r in deployed_models("cloth").items()} == {"dpm": "dpm/cloth-diffusion",
                                                                          "ddm": "ddm/cloth-diffusion"}
    assert len(models_of("cloth")) == sum(len(k.variants) or 1 for k in KINDS.values()) == 6


def test_every_model_is_a_train_stage_of_dvc_yaml_with_its_folder_and_metrics(tmp_path):
    """dvc.yaml's train stages for garments whose names hold a hyphen: the same names as the registry's."""
    shutil.copy(ROOT / "dvc.yaml", tmp_path / "dvc.yaml")
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["garments"] = ["cloth", "long-sleeve"]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    Repo.init(str(tmp_path), no_scm=True)
    with Repo(str(tmp_path)) as repo:
        stages = {s.name: s for s in repo.index.stages}
    trains = {n for n in stages if n.startswith("train_")}
    refs = [r for g in ("cloth", "long-sleeve") for r in models_of(g)]
    assert {r.stage for r in refs} == trains
    for r in refs:
        outs = {str(o.def_path) for o in stages[r.stage].outs}
        assert f"models/{r.folder}" in outs and str(r.metrics_path()) in outs, (r, outs)
        assert f"data/{r.record.input_stage}/{r.garment}" in {str(d.def_path) for d in stages[r.stage].deps}
        assert r.input_stage in stages
