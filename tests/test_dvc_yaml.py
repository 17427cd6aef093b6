"""dvc.yaml names exactly the code each stage runs: the deps cover every package module its verb
imports (from the import graph, tests/stage_imports.py) and list no code it does not import."""
import shutil
from pathlib import Path

from dvc.repo import Repo
from ruamel.yaml import YAML

from stage_imports import package_modules, uncovered, unused

ROOT = Path(__file__).resolve().parents[1]


def _stages(project: Path) -> dict:
    with Repo(str(project)) as repo:
        return {s.name: (s.cmd, [str(Path(d.def_path)) for d in s.deps]) for s in repo.index.stages}


def test_every_stage_lists_the_code_its_verb_imports():
    stages = _stages(ROOT)
    assert {"assets", "simulate@cloth", "evaluate@tshirt", "report"} <= set(stages)
    assert uncovered(ROOT, stages) == {}
    assert unused(ROOT, stages) == {}


def test_import_graph_follows_the_verb_only():
    sim = package_modules(ROOT, "simulate")
    assert Path("uniclothdiff/sim/self_collision.py") in sim and Path("uniclothdiff/config.py") in sim
    assert not any(p.parts[1] in ("models", "evaluation", "serve") for p in sim)  # other verbs' code
    gnn = package_modules(ROOT, "train_gnn")
    assert Path("uniclothdiff/baselines/gnn.py") in gnn
    assert not any(p.parts[1] == "sim" for p in gnn)  # training a model never loads the simulator


def _edited_copy(tmp_path: Path, edit) -> dict:
    """The stages of a copy of dvc.yaml after edit(doc) (the code stays the project's)."""
    yaml = YAML()
    doc = yaml.load((ROOT / "dvc.yaml").read_text())
    edit(doc["stages"])
    with open(tmp_path / "dvc.yaml", "w") as f:
        yaml.dump(doc, f)
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    Repo.init(str(tmp_path), no_scm=True)
    return _stages(tmp_path)


def test_a_removed_dependency_is_reported(tmp_path):
    def edit(stages):
        stages["evaluate"]["do"]["deps"].remove("uniclothdiff/sim")
        stages["train_ddm"]["deps"].remove("uniclothdiff/models")

    missing = uncovered(ROOT, _edited_copy(tmp_path, edit))
    assert set(missing) == {"evaluate@cloth", "evaluate@tshirt", *(f"train_ddm@{g}-{v}" for g in ("cloth", "tshirt")
                                                                 for v in ("diffusion", "regression"))}
    assert "uniclothdiff/sim/cloth.py" in missing["evaluate@cloth"]
    assert "uniclothdiff/models/predictors.py" in missing["train_ddm@cloth-diffusion"]


def test_a_dependency_on_code_it_does_not_import_is_reported(tmp_path):
    stages = _edited_copy(tmp_path, lambda s: s["simulate"]["do"]["deps"].append("uniclothdiff/serve"))
    assert unused(ROOT, stages) == {"simulate@cloth": ["uniclothdiff/serve"], "simulate@tshirt": ["uniclothdiff/serve"]}
