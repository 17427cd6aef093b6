"""The report stage on synthetic stage outputs: tables, figures, missing inputs."""
import subprocess

import numpy as np
import pytest
from synthetic import write_study

from uniclothdiff.cli import main
from uniclothdiff.train.checkpoint import code_fingerprint
from uniclothdiff.report.stage import build_report
from uniclothdiff.report import figures as F
from uniclothdiff.report import tables as T
from uniclothdiff.report.inputs import load_garment
from uniclothdiff.report.provenance import code_hash, commits_with_code, params_hash


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    params = write_study(root)
    summary = build_report(params, root / "reports", root / "data")
    return root, params, summary, (root / "reports" / "tables.md").read_text()


def _rows(md: str, heading: str) -> list[list[str]]:
    """The cells of the first markdown table after a heading."""
    block = md.split(heading, 1)[1]
    lines = [ln for ln in block.splitlines() if ln.startswith("|")]
    out = []
    for ln in lines[2:]:
        out.append([c.strip() for c in ln.strip("|").split("|")])
        if block.split(ln, 1)[1].startswith("\n\n") or block.split(ln, 1)[1].startswith("\n#"):
            break
    return out


def test_formatting_helpers():
    assert T.number(1234.5) == "1234" and T.number(12.345) == "12.3" and T.number(1.2345) == "1.23"
    assert T.number(0.01234) == "0.012" and T.number(float("nan")) == "n/a"
    assert T.ours({"mean": 6035.4, "ci95": 944.2, "n": 32}) == "6035 ± 944"
    assert T.ours({"mean": 5.0, "ci95": None, "n": 1}) == "5.00 (n = 1)"
    lo, hi = T.wilson(9, 10)
    assert 0.59 < lo < 0.60 and 0.98 < hi < 0.99  # the textbook Wilson interval of 9/10
    assert T.rate({"success": 9, "trials": 10}) == "9/10 [60%, 98%]"
    assert T.md_table(["a", "b"], [[1, 2]]) == "| a | b |\n|---|---|\n| 1 | 2 |"


def test_table1_has_our_values_next_to_the_papers_and_says_why_cells_are_empty(study):
    md = study[3]
    rows = {r[1]: r for r in _rows(md, "## Table 1")}
    assert rows["**DPM**"][2:4] == ["1234 ± 100", "2.32 ± 0.21"]
    assert rows["Transformer (DPM w/o diffusion)"][2:8] == ["2469 ± 200", "5.44 ± 0.41", "14.0 ± 1.00",
                                                           "2.17 ± 0.19", "25.0 ± 3.00", "1.61 ± 0.45"]
    assert rows["**DPM**"][8].startswith("not measured [")
    assert "GarmentNets" not in rows  # the paper lists it for the T-shirt only, and we did not run it
    note = rows["**DPM**"][8].split("[")[1].rstrip("]")
    assert f"[{note}] real-world captures: not ingested" in md


def test_table1_says_how_many_edges_of_each_estimate_collapsed_or_tore_and_how_many_self_intersect(study):
    md = study[3]
    header = [ln for ln in md.split("## Table 1", 1)[1].splitlines() if ln.startswith("|")][0]
    assert header.endswith("| edges outside [0.5, 1.25] of rest % | self-intersecting [95% CI] |")
    rows = {r[1]: r for r in _rows(md, "## Table 1")}
    assert rows["**DPM**"][12:] == ["28.5 ± 3.25", "4/4 [51%, 100%]"]  # mean ± CI over items; Wilson interval
    assert rows["Template fit (TRTM-style)"][12:] == ["4.00 (n = 4)", "1/4 [5%, 70%]"]
    # The simulator's states are the reference row: no paper values, no error, nothing outside, nothing crossed.
    assert rows["Ground truth (reference)"][2:] == ["—"] * 10 + ["0.000 ± 0.000", "0/4 [0%, 49%]"]


def test_table5_caption_gives_the_plausibility_of_the_perceived_histories(study):
    caption = study[3].split("## Table 5", 1)[1].split("|", 1)[0]
    assert "26.0 ± 1.50% (cloth) of their edges lie outside [0.5, 1.25] of their rest length" in caption
    assert "2/3 [21%, 94%] (cloth) of them have a self-intersecting frame" in caption
    assert T.percent({"mean": 61.52, "ci95": None, "n": 1}) == "61.5% (n = 1)" and T.percent(None) == "n/a"
    assert "Plausibility" not in study[3].split("## Table 4", 1)[1].split("## Table 5", 1)[0]


def test_metrics_without_plausibility_leave_table1_cells_not_measured_and_table5_as_it_was():
    from types import SimpleNamespace

    notes = T.Notes()
    r = SimpleNamespace(perception={"methods": {"dpm": {k: {"mean": 1.0, "ci95": 0.1, "n": 4}
                                                        for k in ("mse_mm2", "cd_mm", "emd_mm")}}},
                        dynamics={"dynamics_perceived": {"episodes": 3, "horizon": 2, "start_frame": 1,
                                                         "perceived_history_mse_mm2": 5.0}})
    md = T.table1({"cloth": r}, notes)
    rows = {c[1]: c for c in ([x.strip() for x in ln.strip("|").split("|")] for ln in md.splitlines()[2:])}
    note = notes.items.index(T.NO_PLAUSIBILITY) + 1
    assert rows["**DPM**"][12:] == [f"not measured [{note}]"] * 2 and "Ground truth (reference)" not in rows
    assert T.dynamics_protocol({"cloth": r}, "dynamics_perceived").endswith("from the truth).")


def test_dynamics_tables_and_ratios(study):
    md = study[3]
    t4 = {r[1]: r for r in _rows(md, "## Table 4")}
    assert t4["**DDM**"][2:4] == ["100 ± 10.0", "0.05 ± 0.04"]
    assert t4["GNN (AdaptiGraph-style)"][2] == "300 ± 30.0" and t4["No motion (reference)"][3] == "—"
    t5 = {r[1]: r for r in _rows(md, "## Table 5")}
    assert t5["Analytical simulator"][2] == "1200 ± 120" and "Analytical simulator" not in t4
    assert "the DPM history itself is 777 mm² (cloth)" in md
    ratios = {r[0]: r for r in _rows(md, "## Ratios")}
    # ours: evaluate's paired ratio with its bootstrap interval; the paper's 0.75/0.05
    assert ratios["GNN / DDM, ground-truth input"][1:] == ["3.00 [2.40, 3.90]", "15.0"]
    assert ratios["Transformer / DPM, state estimation"][1] == "2.00 [1.50, 2.60]"


def test_manipulation_tables(study):
    md = study[3]
    t2 = {r[1]: r for r in _rows(md, "## Table 2")}
    assert t2["Self"][2:4] == ["3/4 [30%, 95%]", "9"] and t2["Comb."][5] == "3"
    assert t2["Self"][4].startswith("1/1") and t2["Ext."][4].startswith("0/1")  # GNN trials by occlusion
    t3 = {r[0]: r for r in _rows(md, "## Table 3")}
    assert t3["**DDM + DPM**"][1:] == ["1/2 [9%, 91%]", "—", "—", "9"]
    assert t3["GNN + DPM"][2] == "0.500 [0.000, 1.00]"  # paired by trial, bootstrap interval
    assert t3["GNN + DPM"][3] == "20.1 [4.90, 40.0]"  # its final EMD minus DDM + DPM's, paired, mm
    assert t3["Transformer + DPM"][2:4] == ["0.000 (n = 1)", "-3.00 (n = 1)"]
    assert t3["GNN + Transformer"][3] == "n/a"  # no paired trials in the metrics
    extras = _rows(md, "## Planning: embodiment")[0]
    assert extras == ["cloth", "1/2 [9%, 91%]", "0/2 [0%, 66%]", "0.000 [-1.50, 2.50]", "1/2 [9%, 91%]",
                      "2/2 [34%, 100%]", "-7.25 [-12.0, -1.00]"]
    tasks = _rows(md, "Our trials by task:")[0]
    assert tasks[-2:] == ["estimate 4, stall 6", "6"]  # why the trials ended; how many walked away
    assert "| cloth | 0% | 40% |" in md


def test_metrics_from_before_the_final_emd_pairing_say_so_in_tables_2_and_3():
    from types import SimpleNamespace

    plan = {"table3_variants": {"gnn+dpm": {"success": 1, "trials": 2}}, "embodiment": {"gripper": {}},
            "success_vs_threshold": {"45mm": 0.5}}
    notes = T.Notes()
    t3 = T.table3({"cloth": SimpleNamespace(plan=plan)}, notes)
    row = next(ln for ln in t3.splitlines() if ln.startswith("| GNN + DPM"))
    assert "| not measured [1] |" in row and "paired no final EMD" in notes.items[0]
    assert "| not measured [1] |" in T.planning_extras({"cloth": SimpleNamespace(plan=plan)}, notes)


def test_header_and_figure_links(study):
    root, params, summary, md = study
    assert f"- **Code:** source hash `{code_fingerprint()[:12]}`" in md and "commit `" not in md
    assert f"hash `{params_hash(params)}`" in md and len(params_hash(params)) == 12
    # Wall times are apart (`uniclothdiff timings`): the report neither reads nor writes them, so a rerun that
    # only took another time leaves tables.md as it was.
    assert "(timings.md)" in md and "minutes" not in md
    assert not (root / "reports" / "timings.md").exists()
    assert "| cloth | " in md.split("**Data**")[1] and "12 (3 held out)" in md
    figs = sorted((root / "reports" / "figures" / "results").glob("*.png"))
    assert summary["figures"] == len(figs) == 7
    for f in figs:
        assert f.stat().st_size > 5000 and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"(figures/results/{f.name})" in md


def test_each_figure_builder_writes_a_png_on_synthetic_inputs(study, tmp_path):
    root = study[0]
    r = load_garment("cloth", root / "reports", root / "data")
    faces = r.template.faces
    made = [F.dynamics_curves({("cloth", "ground-truth"): r.curves["dynamics_gt"]}, tmp_path / "a.png"),
            F.qualitative_rollouts(r.examples, "dynamics_perceived", faces, tmp_path / "b.png", "t"),
            F.state_estimation(r.examples, faces, tmp_path / "c.png", "t"),
            F.planning_curves({"cloth": r.plan_emd_mean}, {"cloth": r.plan_threshold}, {"cloth": 45.0},
                              tmp_path / "d.png"),
            F.planning_strip(r.plan_example, faces, tmp_path / "e.png", "t"),
            F.edge_ratio_distribution({"cloth": r.edge_ratios, "shirt": r.edge_ratios}, (0.5, 1.25), tmp_path / "f.png")]
    for p in made:
        assert p.stat().st_size > 5000
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.png", "b.png", "c.png", "d.png", "e.png",
                                                          "f.png"]  # no temp files


def test_a_figure_that_fails_leaves_no_file(tmp_path):
    with pytest.raises(KeyError):
        F.state_estimation({}, np.zeros((1, 3), int), tmp_path / "x.png", "t")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("missing, stage", [("reports/metrics/cloth/plan.json", "plan@cloth"),
                                            ("reports/plots/cloth/examples.npz", "evaluate@cloth"),
                                            ("reports/plots/cloth/edge_ratios.csv", "evaluate@cloth"),
                                            ("data/fuse/cloth/manifest.json", "fuse@cloth"),
                                            ("reports/metrics/train_gnn-cloth.json", "train_gnn@cloth")])
def test_a_missing_input_names_the_stage_to_run(tmp_path, missing, stage):
    params = write_study(tmp_path)
    (tmp_path / missing).unlink()
    with pytest.raises(FileNotFoundError, match=rf"{missing}: missing \(run `dvc repro {stage}` first\)"):
        build_report(params, tmp_path / "reports", tmp_path / "data")
    assert not (tmp_path / "reports" / "tables.md").exists()


def test_the_report_is_deterministic_and_reads_no_timing_file(tmp_path):
    params = write_study(tmp_path)
    build_report(params, tmp_path / "reports", tmp_path / "data")
    first = (tmp_path / "reports" / "tables.md").read_text()
    (tmp_path / "reports" / "timings").mkdir()
    (tmp_path / "reports" / "timings" / "plan-cloth.json").write_text('{"stage": "plan@cloth", "wall_s": 540.0}')
    build_report(params, tmp_path / "reports", tmp_path / "data")
    assert (tmp_path / "reports" / "tables.md").read_text() == first
    assert not (tmp_path / "reports" / "timings.md").exists()


def test_the_commits_of_a_code_hash_are_those_whose_committed_report_names_it(study, tmp_path, monkeypatch, capsys):
    md = study[3]
    digest = md.split("source hash `", 1)[1][:12]  # the header's code hash
    repo = tmp_path / "checkout"
    (repo / "reports").mkdir(parents=True)
    monkeypatch.chdir(repo)

    def commit(files: dict, message: str) -> str:
        for name, text in files.items():
            (repo / name).write_text(text)
        git = ["git", "-c", "user.name=test", "-c", "user.email=test@example.com"]
        subprocess.run(git + ["add", *files], check=True, capture_output=True)
        subprocess.run(git + ["commit", "-qm", message], check=True, capture_output=True)
        return subprocess.run(["git", "rev-parse", "HEAD"], check=True, capture_output=True, text=True).stdout.strip()

    subprocess.run(["git", "init", "-q"], check=True)
    older = md.replace(digest, "0123456789ab")  # a report of other code
    first = commit({"reports/tables.md": older}, "report of older code")
    ours = commit({"reports/tables.md": md}, "report of this code")
    commit({"notes.txt": "later\n"}, "a commit that leaves the report alone")
    assert commits_with_code(digest) == [(ours, "report of this code")]
    assert commits_with_code(digest + "5" * 52) == [(ours, "report of this code")]  # a bundle's full code_sha256
    assert commits_with_code("0123456") == [(first, "report of older code")]
    assert commits_with_code("fedcba9876") == []
    assert main(["provenance", digest]) == 0
    assert capsys.readouterr().out == f"{ours[:12]} report of this code\n"
    assert main(["provenance"]) == 0 and capsys.readouterr().out == code_hash() + "\n"
    assert main(["provenance", "fedcba9876"]) == 2
    assert "no committed reports/tables.md names it" in capsys.readouterr().err
    assert main(["provenance", "xyz"]) == 2 and "at least 7 hex digits" in capsys.readouterr().err


def test_a_garment_whose_name_holds_a_hyphen_is_reported(tmp_path):
    """The report parses no stage or file name: `long-sleeve` reads and reports like any garment."""
    params = write_study(tmp_path, garments=("cloth", "long-sleeve"))
    build_report(params, tmp_path / "reports", tmp_path / "data")
    md = (tmp_path / "reports" / "tables.md").read_text()
    assert "| long-sleeve | " in md.split("**Data**")[1] and "| long-sleeve | **DPM** |" in md
    missing = tmp_path / "reports" / "metrics" / "train_ddm-long-sleeve-regression.json"
    missing.unlink()
    with pytest.raises(FileNotFoundError, match=r"run `dvc repro train_ddm@long-sleeve-regression` first"):
        build_report(params, tmp_path / "reports", tmp_path / "data")
