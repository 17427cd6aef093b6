"""The CLI: timing files name their DVC stage and `uniclothdiff timings` tables them; a corrupt model
file is one line on stderr and exit code 2."""
import json
import shutil

import yaml
from helpers import tiny_params_dict

from uniclothdiff.cli import main


def _timing(path, stage, wall_s):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"stage": stage, "wall_s": wall_s, "cpu_count": 2}))


def test_the_timings_verb_tables_the_stage_names_the_files_carry(tmp_path, capsys):
    reports = tmp_path / "reports"
    # File names that are not stage names: the table takes each file's `stage`, not its name.
    _timing(reports / "timings" / "one.json", "train_dpm@long-sleeve-diffusion", 90.0)
    _timing(reports / "timings" / "two.json", "simulate@cloth", 30.0)
    assert main(["timings", "--reports", str(reports)]) == 0
    assert "timings: 2 stage runs, 2.0 min in all" in capsys.readouterr().out
    md = (reports / "timings.md").read_text()
    assert "Minutes on 2 CPU cores:" in md
    rows = [line for line in md.splitlines() if line.startswith("| ") and not line.startswith("| stage ")]
    assert rows == ["| train_dpm@long-sleeve-diffusion | 1.5 |", "| simulate@cloth | 0.5 |", "| **total** | **2.0** |"]
    assert sorted(p.name for p in reports.iterdir()) == ["timings", "timings.md"]  # nothing else written


def test_the_timings_verb_refuses_a_file_without_its_stage_in_one_line(tmp_path, capsys):
    reports = tmp_path / "reports"
    _timing(reports / "timings" / "simulate-cloth.json", "simulate@cloth", 30.0)
    (reports / "timings" / "train_dpm-cloth-diffusion.json").write_text(json.dumps({"verb": "train_dpm", "wall_s": 1}))
    assert main(["timings", "--reports", str(reports)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "train_dpm-cloth-diffusion.json: not a timing file with `stage`" in err
    assert "\n" not in err and not (reports / "timings.md").exists()
    assert main(["timings", "--reports", str(tmp_path / "none")]) == 2
    assert "none: no such folder" in capsys.readouterr().err
    (tmp_path / "none").mkdir()
    assert main(["timings", "--reports", str(tmp_path / "none")]) == 0  # no timing files: says so
    assert "No stage timings recorded." in (tmp_path / "none" / "timings.md").read_text()


def _tiny_params(tmp_path):
    d = tiny_params_dict()
    d["garments"] = ["cloth"]
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_a_stage_verb_writes_its_timing_file_named_after_its_stage(tmp_path, capsys):
    params = _tiny_params(tmp_path)
    reports = tmp_path / "reports"
    assert main(["assets", "--params", str(params), "--out", str(tmp_path / "assets"),
                 "--timing", str(reports / "timings" / "assets.json")]) == 0
    assert "assets: 1 templates (cloth " in capsys.readouterr().out
    record = json.loads((reports / "timings" / "assets.json").read_text())
    assert record["stage"] == "assets" and record["wall_s"] >= 0 and record["cpu_count"] >= 1
    assert main(["timings", "--reports", str(reports)]) == 0
    assert "| assets |" in (reports / "timings.md").read_text()


def test_a_truncated_model_file_fails_evaluate_in_one_line_with_exit_code_2(tmp_path, capsys, monkeypatch):
    from uniclothdiff.assets import load_template
    from uniclothdiff.config import load_params
    from uniclothdiff.data.datasets import PerceptionStats
    from uniclothdiff.registry import models_of
    from uniclothdiff.train.saved import make_net, model_config, save_model

    monkeypatch.delenv("UNICLOTHDIFF_TRACEBACK", raising=False)
    params_path = _tiny_params(tmp_path)
    assert main(["assets", "--params", str(params_path), "--out", str(tmp_path / "assets")]) == 0
    params, template = load_params(params_path), load_template(tmp_path / "assets" / "cloth.npz")
    config, stats = model_config(params, "dpm", "cloth", "diffusion", template, 0.0), PerceptionStats(0.05)
    saved = tmp_path / "saved"
    save_model(saved, make_net("dpm", config["net"], template, stats, init_seed=0), config, stats)
    # Every model folder evaluate needs holds a saved model whose weights file lost its second half.
    for ref in models_of("cloth"):
        folder = tmp_path / "models" / ref.folder
        shutil.copytree(saved, folder)
        weights = folder / "model.safetensors"
        weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    # The upstream data is never read: evaluate loads its models first.
    for stage in ("sim", "fuse"):
        (tmp_path / stage / "cloth").mkdir(parents=True)
        (tmp_path / stage / "cloth" / "manifest.json").write_text("{}")
    capsys.readouterr()
    rc = main(["evaluate", "--garment", "cloth", "--params", str(params_path), "--assets", str(tmp_path / "assets"),
               "--simulate", str(tmp_path / "sim"), "--fuse", str(tmp_path / "fuse"), "--models",
               str(tmp_path / "models"), "--metrics", str(tmp_path / "metrics"), "--plots", str(tmp_path / "plots")])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err
    assert "model.safetensors does not match" in err and "truncated" in err
    assert not (tmp_path / "metrics").exists() and not (tmp_path / "plots").exists()
