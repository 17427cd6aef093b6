"""Shared fixtures: small templates and params built in memory, and the suite's one tiny study
(tests/study.py), built once per run and shared by every test that needs a finished study."""
import fcntl
import os
import shutil
import sys

import pytest
from helpers import default_params_dict
from study import build_study, copy_study, load_study

# One OpenMP thread in every process the suite starts (stages under `dvc repro` included), as in the test
# process itself (_one_torch_thread): two workers share two cores, and the tiny models run many times slower
# on two threads of a busy machine. A test that needs other thread counts sets them for its child.
os.environ["OMP_NUM_THREADS"] = "1"
# Bytecode written and reused: the suite starts a few hundred Python processes (stages, verbs, workers) on
# copies of the package, and where PYTHONDONTWRITEBYTECODE is set each of them compiled the package again.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False

from uniclothdiff.assets import build_template
from uniclothdiff.config import SquareSpec, parse_params


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny models on a shared 2-core machine: two OpenMP threads ran ~20x slower than one."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def cloth_template():
    return build_template("cloth", SquareSpec(kind="square", resolution=25, side_m=0.3), 16, 1e3, 1e-3, 0)


@pytest.fixture(scope="session")
def tshirt_template():
    return build_template("tshirt", parse_params(default_params_dict()).assets.specs["tshirt"], 16, 1e3, 1e-3, 0)


@pytest.fixture
def sim_params():
    return parse_params(default_params_dict()).simulate


STUDY_FIXTURES = {"finished_study", "study_copy"}


@pytest.fixture(scope="session")
def finished_study(tmp_path_factory, worker_id):
    """The tiny study (tests/study.py), built once per test run: read it, never change it (use study_copy).

    Under pytest-xdist every worker sees the same folder, and a lock makes the first one build it."""
    base = tmp_path_factory.getbasetemp()
    root = base if worker_id == "master" else base.parent
    path = root / "finished-study"
    with open(root / "finished-study.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if (path / "second_repro.log").exists():
            return load_study(path)
        shutil.rmtree(path, ignore_errors=True)  # a build that failed halfway
        path.mkdir()
        return build_study(path)


@pytest.fixture
def study_copy(finished_study, tmp_path):
    """A clone of the finished study sharing its DVC cache, for a test that changes params, code or outputs."""
    return copy_study(finished_study, tmp_path / "study")


def pytest_collection_modifyitems(config, items):
    """Tests of the tiny study are marked `study`. Under pytest-xdist (`--dist loadgroup`, scripts/test) the
    ones that read the finished study are one group, run first on one worker, which builds the study while
    the other worker runs the rest of the suite; the ones that clone it come last, on either worker, once
    the study is there."""
    readers, cloners = [], []
    for item in items:
        used = STUDY_FIXTURES & set(getattr(item, "fixturenames", ()))
        if used:
            item.add_marker(pytest.mark.study)
        if used == {"finished_study"}:
            item.add_marker(pytest.mark.xdist_group("study"))
            readers.append(item)
        elif used:
            cloners.append(item)
    moved = set(map(id, readers + cloners))
    items[:] = readers + [item for item in items if id(item) not in moved] + cloners
