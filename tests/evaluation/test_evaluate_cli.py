"""The evaluate verb refuses missing inputs with one line naming the stage to run."""
import yaml
from helpers import tiny_params_dict

from uniclothdiff.cli import main


def test_evaluate_names_the_missing_upstream_stage(tmp_path, capsys):
    params = tmp_path / "params.yaml"
    d = tiny_params_dict()
    d["garments"] = ["cloth"]
    params.write_text(yaml.safe_dump(d))
    assert main(["assets", "--params", str(params), "--out", str(tmp_path / "assets")]) == 0
    capsys.readouterr()
    args = ["evaluate", "--garment", "cloth", "--params", str(params), "--assets", str(tmp_path / "assets"),
            "--simulate", str(tmp_path / "sim"), "--fuse", str(tmp_path / "fuse"), "--models", str(tmp_path / "m"),
            "--metrics", str(tmp_path / "metrics"), "--plots", str(tmp_path / "plots")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "run `dvc repro simulate@cloth` first" in err
    assert not (tmp_path / "metrics").exists() and not (tmp_path / "plots").exists()
    assert main(args[:-4] + ["--garment", "tshirt"]) == 2
    assert "not in garments" in capsys.readouterr().err
