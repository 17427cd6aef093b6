"""Tests for uniclothdiff.flows.map_items (Prefect flow over a task runner)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

TESTS_DIR = Path(__file__).resolve().parent
REPO_ROOT = TESTS_DIR.parent
if str(TESTS_DIR) not in sys.path:  # worker processes (spawned) inherit sys.path
    sys.path.insert(0, str(TESTS_DIR))

import flow_helpers as h  # noqa: E402

from uniclothdiff.flows import MapItemError, map_items  # noqa: E402

ITEMS = list(range(6))
EXPECTED = [h.describe(x) for x in ITEMS]


def test_import_is_cheap():
    code = "import sys, uniclothdiff.flows; print('prefect' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO_ROOT, check=True)
    assert out.stdout.strip() == "False"


def test_results_in_order_independent_of_workers():
    one = map_items(h.describe, ITEMS, workers=1)
    two = map_items(h.describe, ITEMS, workers=2, desc="two")
    assert one == EXPECTED
    assert two == EXPECTED
    assert map_items(h.describe, [], workers=2) == []


@pytest.mark.parametrize("workers", [1, 2])
def test_transient_failure_is_retried(tmp_path, workers):
    items = [(str(tmp_path), x) for x in range(4)]
    assert map_items(h.fail_once, items, workers=workers, retries=1) == [0, 10, 20, 30]
    assert (tmp_path / "failed-2").exists()


@pytest.mark.parametrize("workers", [1, 2])
def test_persistent_failure_names_the_item(workers):
    with pytest.raises(MapItemError) as info:
        map_items(h.always_fail_on_three, range(5), workers=workers, retries=1, desc="jobs")
    message = str(info.value)
    assert "\n" not in message
    assert "item 3" in message and "bad item 3" in message and "ValueError" in message
    assert "2 attempt" in message


def test_crashed_worker_is_retried(tmp_path):
    items = [(str(tmp_path), x) for x in range(4)]
    assert map_items(h.crash_once, items, workers=2) == [100, 101, 102, 103]
    assert (tmp_path / "crashed-1").exists()


def test_dask_cluster_matches_local():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        result = map_items(h.describe, ITEMS, dask_address=cluster.scheduler_address)
    assert result == EXPECTED


def test_normal_run_has_clean_stderr(tmp_path):
    script = tmp_path / "run_map.py"
    script.write_text(textwrap.dedent("""
        import flow_helpers
        from uniclothdiff.flows import map_items

        if __name__ == "__main__":
            print(map_items(flow_helpers.square, range(4), workers=2, desc="squares"))
    """))
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS_DIR), str(REPO_ROOT)])
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[0, 1, 4, 9]"
    assert "squares" in out.stderr and "4/4" in out.stderr
    for bad in ("Traceback", "ERROR", "WARNING", "Warning"):
        assert bad not in out.stderr, out.stderr
