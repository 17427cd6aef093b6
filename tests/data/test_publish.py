"""The publish step: an output folder appears whole, with its manifest, or the previous one stays."""
import json

import pytest

from uniclothdiff.data.publish import partial_folder, publishing


def _old_output(tmp_path):
    out = tmp_path / "stage" / "cloth"
    out.mkdir(parents=True)
    (out / "old.txt").write_text("old")
    return out


def test_a_finished_block_replaces_the_output_with_the_partial_folder_and_its_manifest(tmp_path):
    out = _old_output(tmp_path)
    partial_folder(out).mkdir()
    (partial_folder(out) / "stale.txt").write_text("a killed run's")
    manifest = {"sha256": {}}
    with publishing(out, manifest) as tmp:
        assert tmp == tmp_path / "stage" / "cloth.partial" and list(tmp.iterdir()) == []  # the stale one is gone
        (tmp / "new.txt").write_text("new")
        manifest["sha256"]["new.txt"] = "filled in while writing"
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "new.txt"]
    assert json.loads((out / "manifest.json").read_text()) == {"sha256": {"new.txt": "filled in while writing"}}
    assert not partial_folder(out).exists()


def test_a_failed_block_leaves_the_previous_output_and_no_partial_folder(tmp_path):
    out = _old_output(tmp_path)
    with pytest.raises(RuntimeError, match="check failed"):
        with publishing(out, {"sha256": {}}) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("check failed")
    assert [p.name for p in out.iterdir()] == ["old.txt"]
    assert not partial_folder(out).exists()


def test_without_a_manifest_the_block_writes_its_own_and_missing_parents_are_made(tmp_path):
    out = tmp_path / "models" / "bundle"
    with publishing(out) as tmp:
        (tmp / "manifest.json").write_text("{}\n")
    assert [p.name for p in out.iterdir()] == ["manifest.json"]
