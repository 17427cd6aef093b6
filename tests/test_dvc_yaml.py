"""dvc.yaml names exactly the code each stage runs: the deps cover every package module its verb
imports (from the import graph, tests/stage_imports.py) and list no code it does not import."""
import re
import shlex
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
    # Other verbs' code: only their params sections (config.py validates the whole file) and package inits.
    schema = ("config.py", "__init__.py")
    assert not any(p.parts[1] in ("models", "evaluation", "serve", "kinds", "train") and p.name not in schema
                   for p in sim)
    gnn = package_modules(ROOT, "train_gnn")
    assert Path("uniclothdiff/baselines/gnn.py") in gnn and Path("uniclothdiff/kinds/gnn.py") in gnn
    assert not any(p.parts[1] == "sim" and p.name not in schema for p in gnn)  # training never loads the simulator
    # A train stage loads its own kind's module only: the DPM's does not depend on the GNN's code.
    dpm = package_modules(ROOT, "train_dpm")
    assert Path("uniclothdiff/kinds/dpm.py") in dpm
    assert not any(p.parts[1] == "baselines" or p.name in ("gnn.py", "ddm.py", "template_fit.py") for p in dpm)


def test_timing_files_are_side_outputs_of_no_stage():
    """Every stage writes its wall time to reports/timings/, but no stage declares it (not an out, metric or plot,
    and not a dependency of the report), so a rerun that only took another time leaves dvc.lock as it was."""
    with Repo(str(ROOT)) as repo:
        stages = list(repo.index.stages)
    declared = {s.name: [str(Path(o.def_path)) for o in s.outs] + [str(Path(d.def_path)) for d in s.deps]
                for s in stages}
    assert not {n: [p for p in paths if p.startswith("reports/timings")] for n, paths in declared.items()
                if any(p.startswith("reports/timings") for p in paths)}
    report = next(s for s in stages if s.name == "report")
    assert {"reports/metrics", "reports/plots"} <= {str(Path(d.def_path)) for d in report.deps}


def test_each_stage_records_its_time_under_its_own_dvc_stage_name():
    """The name a timing file carries is the DVC stage's (verb, verb@garment or verb@garment-variant), made
    from the parsed arguments, so a garment with a hyphen (long-sleeve) keeps its name."""
    from uniclothdiff.cli import _stage_name, build_parser

    with Repo(str(ROOT)) as repo:
        stages = list(repo.index.stages)
    files = set()
    for s in stages:
        argv = shlex.split(s.cmd)
        verb = re.search(r'run\("([\w\-]+)"\)', (ROOT / argv[1]).read_text()).group(1)
        args = build_parser().parse_args([verb, *argv[2:]])
        assert args.timing and Path(args.timing).parent == Path("reports/timings"), s.name
        assert _stage_name(args) == s.name
        files.add(args.timing)
    assert len(files) == len(stages)  # one file per stage
    args = build_parser().parse_args(["train_dpm", "--garment", "long-sleeve", "--variant", "regression",
                                      "--metrics", "m.json", "--live", "live"])
    assert _stage_name(args) == "train_dpm@long-sleeve-regression"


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
        stages["evaluate"]["do"]["deps"].remove("uniclothdiff/sim/cloth.py")
        stages["train_ddm"]["deps"].remove("uniclothdiff/models/predictors.py")

    missing = uncovered(ROOT, _edited_copy(tmp_path, edit))
    assert set(missing) == {"evaluate@cloth", "evaluate@tshirt", *(f"train_ddm@{g}-{v}" for g in ("cloth", "tshirt")
                                                                 for v in ("diffusion", "regression"))}
    assert "uniclothdiff/sim/cloth.py" in missing["evaluate@cloth"]
    assert "uniclothdiff/models/predictors.py" in missing["train_ddm@cloth-diffusion"]


def test_a_dependency_on_code_it_does_not_import_is_reported(tmp_path):
    stages = _edited_copy(tmp_path, lambda s: s["simulate"]["do"]["deps"].append("uniclothdiff/serve/app.py"))
    assert unused(ROOT, stages) == {"simulate@cloth": ["uniclothdiff/serve/app.py"],
                                    "simulate@tshirt": ["uniclothdiff/serve/app.py"]}


def _plot_files() -> dict[str, set[str]]:
    """Top-level plot id -> the data files it draws."""
    plots = YAML(typ="safe").load((ROOT / "dvc.yaml").read_text())["plots"]
    out = {}
    for entry in plots:
        (pid, spec), = entry.items()
        y = spec.get("y", {})
        out[pid] = set(y) if isinstance(y, dict) else set()
    return out


def test_every_garment_of_params_has_its_plots_and_every_models_curves():
    """A garment added to params.yaml gets its dynamics, planning and training-curve plots, or this fails."""
    from uniclothdiff.config import load_params
    from uniclothdiff.registry import models_of

    plots = _plot_files()
    drawn = set().union(*plots.values())
    for g in load_params(ROOT / "params.yaml").garments:
        for family, csv in (("dynamics_gt", "dynamics_gt"), ("dynamics_perceived", "dynamics_perceived"),
                            ("plan_threshold", "plan_threshold"), ("plan_emd", "plan_emd_mean")):
            assert plots.get(f"{family}_{g}") == {f"reports/plots/{g}/{csv}.csv"}, (family, g)
        for ref in models_of(g):
            live = f"reports/live/{ref.stage.replace('@', '-')}/plots/metrics"
            assert {f"{live}/train/loss.tsv", f"{live}/val/mse_m2.tsv"} <= drawn, ref.stage
            if not ref.record.perception:  # the checkpoint score of a dynamics model
                assert f"{live}/val/rollout_mse_m2.tsv" in drawn, ref.stage


def test_the_studys_metrics_are_the_headline_files_and_every_dvclive_folder_is_an_output():
    """`dvc metrics show` reads one small headline.json per garment; the detail metric files and each train
    stage's whole dvclive folder (metrics.json with its plots) are outputs."""
    with Repo(str(ROOT)) as repo:
        stages = list(repo.index.stages)
        metrics = {str(o.def_path) for s in stages for o in s.outs if o.metric}
        outs = {str(o.def_path) for s in stages for o in s.outs}
    from uniclothdiff.config import load_params

    garments = load_params(ROOT / "params.yaml").garments
    assert metrics == {f"reports/metrics/{g}/headline.json" for g in garments}
    for g in garments:
        assert {f"reports/metrics/{g}/{f}.json" for f in ("perception", "dynamics_gt", "dynamics_perceived",
                                                         "plan")} <= outs
    live = {o for o in outs if o.startswith("reports/live/")}
    assert live and all(o.count("/") == 2 for o in live)  # reports/live/<stage>, not its plots subfolder
