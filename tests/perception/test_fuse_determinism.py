"""A fuse job's output is a function of its inputs alone: not of the host's BLAS kernels or thread counts.

numpy hands vector norms, small matrix products and SVDs to OpenBLAS, whose kernel is picked at run
time from the CPU; before perception/exact.py this changed camera poses (and so points) by an ulp from
one host to another. OPENBLAS_CORETYPE makes a second process use another CPU's kernels here.
"""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import grid_cloth, table_rows
from helpers import tiny_params_dict

import uniclothdiff
from uniclothdiff.config import parse_params
from uniclothdiff.perception.stage import FuseJob, State, run_fuse_job

# The second process builds the same job itself and writes its rows as plain arrays (no pickle).
_CHILD = """
import sys
import numpy as np
from test_fuse_determinism import _job, _arrays
from uniclothdiff.perception.stage import run_fuse_job
np.savez(sys.argv[1], **_arrays(run_fuse_job(_job())))
"""


def _job() -> FuseJob:
    d = tiny_params_dict()
    d["fuse"].update(points=256, image_scale=0.25, occlusion={"self": 0.34, "external": 0.33, "combined": 0.33})
    p = parse_params(d)
    v, f = grid_cloth(16)
    states = []
    for i in range(4):  # a wavy, tilted sheet: self-occlusion, grazing returns and edges in every view
        w = v.copy()
        w[:, 2] += 0.03 * np.sin(9.0 * w[:, 0] + i) * np.cos(7.0 * w[:, 1]) + 0.04 + 0.1 * w[:, 0] * (i % 2)
        states.append(State(w, table_rows(), "perception", i, -1, "train"))
    return FuseJob(f, p.fuse, p.seed, "cloth", tuple(states))


def _arrays(result) -> dict[str, np.ndarray]:
    """A fuse job's rows as {"<row>.<key>": array}."""
    assert all(r is not None for r, _ in result)
    return {f"{i}.{k}": np.asarray(v) for i, (r, _) in enumerate(result) for k, v in r.items()}


def _assert_identical(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k


def test_a_fuse_job_gives_the_same_bits_again_in_process_and_with_other_blas_kernels_and_threads(tmp_path):
    job = _job()
    here = run_fuse_job(job)
    assert {r["occlusion"] for r, _ in here} >= {"self"} and len({r["occlusion"] for r, _ in here}) >= 2
    _assert_identical(_arrays(here), _arrays(run_fuse_job(job)))

    tests = Path(__file__).resolve().parent
    path = os.pathsep.join(map(str, (Path(uniclothdiff.__file__).parents[1], tests, tests.parent)))
    env = dict(os.environ, OMP_NUM_THREADS="2", OPENBLAS_NUM_THREADS="2", OPENBLAS_CORETYPE="Sandybridge",
               PYTHONPATH=path)
    subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path / "out.npz")], env=env, check=True, timeout=900)
    with np.load(tmp_path / "out.npz", allow_pickle=False) as other:
        _assert_identical(_arrays(here), dict(other))
