"""reports/summary.md on synthetic metrics: the headline rows and their intervals, n/a for what is missing."""
import json
import shutil

import pytest
from synthetic import write_study

from uniclothdiff.report.profile import publish
from uniclothdiff.report.stage import build_report
from uniclothdiff.report.summary import SUMMARY, main, read_metrics, render, write_summary


def _rows(md: str, garment: str) -> dict[str, list[str]]:
    """{claim: [ours, paired n, paper, verdict]} of a garment's table."""
    block = md.split(f"## {garment}\n", 1)[1].split("\n## ", 1)[0]
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in block.splitlines() if ln.startswith("|")]
    return {r[0]: r[1:] for r in cells[2:]}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    params = write_study(root, garments=("cloth", "long-sleeve"))
    build_report(params, root / "reports", root / "data")
    return root


def test_the_report_stage_writes_the_headline_rows_with_their_paired_intervals(study):
    md = (study / "reports" / SUMMARY).read_text()
    rows = _rows(md, "cloth")
    assert len(rows) == 11
    # synthetic.py: dynamics ratios v / base with [0.8, 1.3] x v / base over 3 episodes; perception 2.0 [1.5, 2.6]
    assert rows["GNN / DDM, ground-truth input"] == ["3.00 [2.40, 3.90]", "3", "15.0", "holds"]
    assert rows["Transformer / DDM, perceived input"] == ["2.00 [1.60, 2.60]", "3", "1.97", "holds"]
    assert rows["Transformer / DPM, state estimation"] == ["2.00 [1.50, 2.60]", "4", "2.34", "holds"]
    assert rows["Template fit / DPM, state estimation"] == ["2.43 [1.90, 3.10]", "4", "2.19", "holds"]
    # fold trials: 1/2 for every variant (Wilson 95%), the paper's 9, 6 and 3 of 10
    assert rows["DDM + DPM fold success"] == ["1/2 [9%, 91%]", "2", "9/10", "—"]
    assert rows["GNN + DPM fold success"][2] == "6/10" and rows["Transformer + DPM fold success"][2] == "3/10"
    gnn = rows["DDM + DPM minus GNN + DPM, fold success (paired by trial)"]
    assert gnn == ["0.500 [0.000, 1.00]", "2", "0.300", "not resolved (CI includes 0)"]
    tr = rows["DDM + DPM minus Transformer + DPM, fold success (paired by trial)"]
    assert tr == ["0.000 (n = 1)", "1", "0.600", "no interval (n = 1)"]
    # a garment the paper does not report: ours, and "—" in the paper's column
    ls = _rows(md, "long-sleeve")
    assert ls["GNN / DDM, ground-truth input"][:3] == ["3.00 [2.40, 3.90]", "3", "—"]
    assert ls["DDM + DPM fold success"][2] == "—"
    assert "[tables.md](tables.md)" in md and "[README.md](README.md)" in md


def test_the_summary_from_the_metric_files_alone_is_the_stages(study):
    reports = study / "reports"
    (reports / "README.md").write_text("# reports\n")  # present in the repository: links stay as they are
    try:
        assert render(read_metrics(reports)) == (reports / SUMMARY).read_text()
        assert list(read_metrics(reports)) == ["cloth", "long-sleeve"]  # the folders under metrics/, sorted
    finally:
        (reports / "README.md").unlink()


def test_a_reversed_ordering_and_missing_metrics_read_na_with_what_is_missing(tmp_path):
    write_study(tmp_path)
    m = tmp_path / "reports" / "metrics" / "cloth"
    perception = json.loads((m / "perception.json").read_text())
    perception["ratios"]["transformer_over_dpm"] = {"ratio": 0.5, "ci95_lo": 0.4, "ci95_hi": 0.7, "n": 4}
    del perception["ratios"]["template_fit_over_dpm"]
    (m / "perception.json").write_text(json.dumps(perception))
    (m / "dynamics_perceived.json").unlink()
    plan = json.loads((m / "plan.json").read_text())
    del plan["table3_variants"]["gnn+dpm"], plan["table3_differences"]["ddm+dpm_minus_gnn+dpm"]
    (m / "plan.json").write_text(json.dumps(plan))
    rows = _rows(write_summary(tmp_path / "reports").read_text(), "cloth")
    assert rows["Transformer / DPM, state estimation"] == ["0.500 [0.400, 0.700]", "4", "2.34", "reversed"]
    assert rows["Template fit / DPM, state estimation"] == [
        "n/a", "", "2.19", "n/a: perception.json has no ratio template_fit_over_dpm"]
    for claim in ("GNN / DDM, perceived input", "Transformer / DDM, perceived input"):
        assert rows[claim][0] == "n/a" and rows[claim][3] == "n/a: no metrics/cloth/dynamics_perceived.json"
    assert rows["GNN / DDM, ground-truth input"][0] == "3.00 [2.40, 3.90]"  # the other files still count
    assert rows["GNN + DPM fold success"] == ["n/a", "", "6/10", "n/a: plan.json has no table3_variants.gnn+dpm"]
    assert rows["DDM + DPM minus GNN + DPM, fold success (paired by trial)"][::3] == [
        "n/a", "n/a: plan.json has no table3_differences.ddm+dpm_minus_gnn+dpm"]
    (m / "plan.json").unlink()
    rows = _rows(write_summary(tmp_path / "reports").read_text(), "cloth")
    assert rows["DDM + DPM fold success"][::3] == ["n/a", "n/a: no metrics/cloth/plan.json"]


def test_the_verb_writes_a_published_profiles_summary_with_links_one_level_up(study, tmp_path, capsys):
    run = tmp_path / "run"
    (run / "reports").mkdir(parents=True)
    for p in ("metrics", "plots", "figures"):
        shutil.copytree(study / "reports" / p, run / "reports" / p)
    for p in ("tables.md", "timings.md"):
        (run / "reports" / p).write_text("x\n")
    (run / "dvc.lock").write_text("schema: '2.0'\n")
    dst = publish(run, tmp_path / "reports" / "repro", "abc123", "params/repro.yaml", 60.0, cores=2)
    text = (dst / SUMMARY).read_text()
    assert "[README.md](../README.md)" in text and "[tables.md](tables.md)" in text
    assert _rows(text, "cloth")["GNN / DDM, ground-truth input"][0] == "3.00 [2.40, 3.90]"
    (dst / SUMMARY).unlink()
    assert main([str(dst)]) == 0 and (dst / SUMMARY).read_text() == text
    assert f"-> {dst / SUMMARY}" in capsys.readouterr().out
    assert main([str(tmp_path / "nowhere")]) == 2
    assert "metrics: missing" in capsys.readouterr().err


def _flat(d: dict, at: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{at}{k}."))
        else:
            out[f"{at}{k}"] = v
    return out


def test_the_headline_file_holds_the_summarys_claims_as_numbers_in_few_rows(study, tmp_path, capsys):
    """headline.json (the `headline` verb, the study's DVC metrics): the summary's ratios with their intervals,
    no motion / DDM from perceived input, fold successes and paired differences, the DPM's MSE and EMD; at
    most 40 values, so `dvc metrics show` stays readable; a garment without its metric files is refused."""
    from uniclothdiff.cli import main as cli
    from uniclothdiff.report.summary import HEADLINE, headline

    assert cli(["headline", "--garment", "cloth", "--reports", str(study / "reports")]) == 0
    got = json.loads((study / "reports" / "metrics" / "cloth" / HEADLINE).read_text())
    assert got == headline(read_metrics(study / "reports", ["cloth"])["cloth"])
    flat = _flat(got)
    assert len(flat) <= 40
    assert flat["ratios.gnn_over_ddm_gt.ratio"] == pytest.approx(3.0)
    assert (flat["ratios.gnn_over_ddm_gt.ci95_lo"], flat["ratios.gnn_over_ddm_gt.ci95_hi"]) == pytest.approx((2.4, 3.9))
    assert flat["ratios.template_fit_over_dpm_perception.ratio"] == pytest.approx(2.43, abs=5e-3)
    assert (flat["fold.ddm+dpm.success"], flat["fold.ddm+dpm.trials"]) == (1, 2)
    assert "fold.ddm+dpm_minus_gnn+dpm.difference" in flat and flat["dpm.mse_mm2"] > 0
    empty = tmp_path / "reports"
    (empty / "metrics" / "cloth").mkdir(parents=True)
    assert cli(["headline", "--garment", "cloth", "--reports", str(empty)]) == 2
    assert "no perception.json" in capsys.readouterr().err
    # Missing tables give nulls under the same keys, so experiments without them still line up in DVC.
    missing = _flat(headline(read_metrics(empty, ["cloth"])["cloth"]))
    assert missing.keys() == flat.keys() and set(missing.values()) == {None}
