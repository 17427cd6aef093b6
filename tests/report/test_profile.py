"""Publishing a profile run under reports/<name>/: the layout, the header, and nothing lost on failure."""
import pytest

from uniclothdiff.report.profile import main, publish


def _run(root, tag="new"):
    rep = root / "reports"
    for d in ("metrics/cloth", "plots/cloth", "figures/results"):
        (rep / d).mkdir(parents=True, exist_ok=True)
    (rep / "tables.md").write_text(f"# Results {tag}\n")
    (rep / "timings.md").write_text("| stage | s |\n")
    (rep / "metrics" / "cloth" / "perception.json").write_text("{}")
    (rep / "plots" / "cloth" / "dynamics_gt.csv").write_text("step\n")
    (rep / "figures" / "results" / "x.png").write_bytes(b"png")
    (root / "dvc.lock").write_text("schema: '2.0'\n")
    return root


def test_a_profile_run_is_published_whole_with_its_commit_and_wall_time(tmp_path):
    run = _run(tmp_path / "run")
    dst = publish(run, tmp_path / "reports" / "repro", "abc123", "params/repro.yaml", 3000.0, cores=2)
    text = (dst / "tables.md").read_text()
    assert text.startswith("> **Profile run.** `params/repro.yaml` at commit `abc123`")
    assert "50.0 min of wall time on 2 cores" in text and text.endswith("# Results new\n")
    for p in ("metrics/cloth/perception.json", "plots/cloth/dynamics_gt.csv", "figures/results/x.png",
              "timings.md", "dvc.lock"):
        assert (dst / p).is_file()


def test_links_to_what_the_copy_lacks_point_one_level_up(tmp_path):
    run = _run(tmp_path / "run")
    (run / "reports" / "tables.md").write_text("How to read it: [README.md](README.md); [t](timings.md), "
                                               "[x](figures/results/x.png), [w](https://dvc.org), [s](#table-1)\n")
    text = (publish(run, tmp_path / "reports" / "repro", "c", "p.yaml", 60.0) / "tables.md").read_text()
    assert ("[README.md](../README.md); [t](timings.md), [x](figures/results/x.png), [w](https://dvc.org), "
            "[s](#table-1)") in text


def test_an_incomplete_run_leaves_the_previous_results_in_place(tmp_path, capsys):
    dst = publish(_run(tmp_path / "old", "old"), tmp_path / "repro", "c1", "p.yaml", 60.0)
    broken = _run(tmp_path / "broken")
    (broken / "reports" / "timings.md").unlink()
    with pytest.raises(ValueError, match="lacks timings.md"):
        publish(broken, dst, "c2", "p.yaml", 60.0)
    assert "# Results old" in (dst / "tables.md").read_text()
    assert main([str(broken), str(dst), "--commit", "c2", "--profile", "p.yaml", "--wall-s", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lacks timings.md" in err[0]
    assert not list(tmp_path.glob(".repro.*"))
