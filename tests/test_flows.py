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


def test_prefect_home_is_in_the_working_directory_unless_set(tmp_path):
    code = "import os, uniclothdiff.flows; print(os.environ['PREFECT_HOME'])"
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_HOME"}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")])
    run = lambda e: subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,  # noqa: E731
                                   cwd=tmp_path, env=e, check=True).stdout.strip()
    assert run(env) == str(tmp_path / ".prefect")
    assert run({**env, "PREFECT_HOME": str(tmp_path / "mine")}) == str(tmp_path / "mine")


def test_results_in_order_independent_of_workers():
    one = map_items(h.describe, ITEMS, workers=1)
    two = map_items(h.describe, ITEMS, workers=2, desc="two")
    assert one == EXPECTED
    assert two == EXPECTED
    assert map_items(h.describe, [], workers=2) == []


def test_transient_failure_is_retried_in_process(tmp_path):
    items = [(str(tmp_path), x) for x in range(4)]
    assert map_items(h.fail_once, items, workers=1, retries=1) == [0, 10, 20, 30]
    assert (tmp_path / "failed-2").exists()


def test_transient_failure_and_worker_crash_are_retried(tmp_path):
    # item 2 raises once (Prefect task retry); item 1 kills its worker once
    # (the broken process pool is replaced by a fresh flow run for unfinished items)
    items = [(str(tmp_path), x) for x in range(4)]
    assert map_items(h.flaky, items, workers=2, retries=1) == [0, 10, 20, 30]
    assert (tmp_path / "failed-2").exists() and (tmp_path / "crashed-1").exists()


@pytest.fixture(scope="module")
def dask_address():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_dask_cluster_matches_local(dask_address):
    assert map_items(h.describe, ITEMS, dask_address=dask_address) == EXPECTED


@pytest.mark.parametrize("where", ["in-process", "dask"])
def test_persistent_failure_names_the_item(where, request):
    address = request.getfixturevalue("dask_address") if where == "dask" else None
    with pytest.raises(MapItemError) as info:
        map_items(h.always_fail_on_three, range(5), dask_address=address, retries=1, desc="jobs")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("jobs: item 3 (3) failed after 2 attempt(s)")
    assert "ValueError: bad item 3" in message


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
                         cwd=tmp_path, env=env, timeout=1800)  # far above its ~40 s: load slows, never fails it
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[0, 1, 4, 9]"
    assert "squares" in out.stderr and "4/4" in out.stderr
    for bad in ("Traceback", "ERROR", "WARNING", "Warning"):
        assert bad not in out.stderr, out.stderr
