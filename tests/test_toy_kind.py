"""A new model kind is its module, one registry line and its params section: trained by the train stage's
code and evaluated next to the others on the tiny study, with no other change to the package."""
import copy
import json

import yaml

from uniclothdiff import registry
from uniclothdiff.assets import load_template
from uniclothdiff.config import parse_params
from uniclothdiff.evaluation.stage import evaluate_garment
from uniclothdiff.train.fitting import fit


def test_a_fifth_kind_trains_and_is_evaluated_beside_the_others(finished_study, tmp_path, monkeypatch):
    study = finished_study.root
    # The one registry line, and the kind's section in params.yaml (here: the tiny DDM's, one future step).
    monkeypatch.setitem(registry.KINDS, "toy", registry.Kind("toy", "DDMParams", "simulate", False,
                                                             "a one-step dynamics Transformer", module="toy_kind"))
    raw = yaml.safe_load((study / "params.yaml").read_text())
    raw["toy"] = {**copy.deepcopy(raw["ddm"]), "future": 1, "commit": 1}
    params = parse_params(raw)
    ref = registry.ModelRef("toy", "cloth")
    assert ref.stage == "train_toy@cloth" and ref.role == "toy" and "toy" in registry.dynamics_models("cloth")

    template = load_template(study / "data" / "assets" / "cloth.npz")
    models = tmp_path / "models"
    for other in registry.models_of("cloth"):  # the study's six models, read in place
        if other.kind != "toy":
            (models / other.folder).parent.mkdir(parents=True, exist_ok=True)
            (models / other.folder).symlink_to(study / "models" / other.folder)
    m = fit(params, "toy", "cloth", "regression", template, study / "data" / "simulate" / "cloth",
            models / ref.folder, tmp_path / "toy.json", tmp_path / "live", tmp_path / "checkpoints")
    assert m["steps"] == params.toy.steps and m["train_items"] > 0
    saved = json.loads((models / ref.folder / "model.json").read_text())["config"]
    assert saved["kind"] == "toy" and saved["net"]["n_future"] == 1

    r = evaluate_garment(params, "cloth", template, study / "data" / "simulate" / "cloth",
                         study / "data" / "fuse" / "cloth", models, tmp_path / "metrics", tmp_path / "plots")
    for table in ("dynamics_gt", "dynamics_perceived"):
        rows = r[table]["methods"]
        assert {"ddm", "transformer", "gnn", "toy"} <= set(rows)
        assert rows["toy"]["mse_mm2"]["mean"] > 0
