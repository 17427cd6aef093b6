"""A garment named `long-sleeve` (a hyphen in its key) through a tiny study: assets -> simulate -> fuse ->
the six models -> evaluate -> plan -> report, by `dvc repro report` in a scratch copy of the project."""
import json

from helpers import run, scratch_study, tiny_params_dict

G = "long-sleeve"


def test_a_long_sleeve_garment_runs_from_assets_to_the_report(tmp_path):
    d = tiny_params_dict()
    d["garments"] = [G]
    specs = d["assets"]["specs"]
    specs[G] = {**specs.pop("longsleeve"), "resolution": 7}
    del specs["cloth"], specs["tshirt"]
    d["simulate"].update(episodes=3, steps_min=3, steps_max=3)
    d["evaluate"]["horizon"] = {G: 2}
    d["plan"].update(tasks={G: ["pull"]}, fold_task={G: "pull"}, variant_trials=0, uncertainty_weight=0.0)
    project = scratch_study(tmp_path, d)
    out = run(["dvc", "repro", "report"], project)
    assert "Traceback" not in out and "ERROR" not in out
    for stage in ("assets", f"simulate@{G}", f"fuse@{G}", f"train_dpm@{G}-diffusion", f"train_ddm@{G}-regression",
                  f"train_gnn@{G}", f"train_template_fit@{G}", f"evaluate@{G}", f"plan@{G}", "report"):
        assert f"Running stage '{stage}'" in out, stage
    metrics = project / "reports" / "metrics" / G
    assert json.loads((metrics / "dynamics_gt.json").read_text())["horizon"] >= 1
    assert (metrics / "plan.json").exists()
    md = (project / "reports" / "tables.md").read_text()
    assert f"| {G} |" in md
