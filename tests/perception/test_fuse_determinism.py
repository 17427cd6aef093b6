"""A fuse job's output is a function of its inputs alone: not of the host's BLAS kernels or thread counts.

numpy hands vector norms, small matrix products and SVDs to OpenBLAS, whose kernel is picked at run
time from the CPU; before perception/exact.py this changed camera poses (and so points) by an ulp from
one host to another. OPENBLAS_CORETYPE makes a second process use another CPU's kernels here.
"""
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import grid_cloth, table_rows
from helpers import tiny_params_dict

import uniclothdiff
from uniclothdiff.config import parse_params
from uniclothdiff.perception.dataset import FuseJob, State, run_fuse_job

_CHILD = """
import pickle, sys
from uniclothdiff.perception.dataset import run_fuse_job
job = pickle.load(open(sys.argv[1], "rb"))
pickle.dump(run_fuse_job(job), open(sys.argv[2], "wb"))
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


def _assert_identical(a, b):
    assert len(a) == len(b)
    for (ra, _), (rb, _) in zip(a, b):
        assert ra is not None and rb is not None and ra.keys() == rb.keys()
        for k in ra:
            x, y = np.asarray(ra[k]), np.asarray(rb[k])
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k


def test_a_fuse_job_gives_the_same_bits_again_in_process_and_with_other_blas_kernels_and_threads(tmp_path):
    job = _job()
    here = run_fuse_job(job)
    assert {r["occlusion"] for r, _ in here} >= {"self"} and len({r["occlusion"] for r, _ in here}) >= 2
    _assert_identical(here, run_fuse_job(job))

    (tmp_path / "job.pkl").write_bytes(pickle.dumps(job))
    env = dict(os.environ, OMP_NUM_THREADS="2", OPENBLAS_NUM_THREADS="2", OPENBLAS_CORETYPE="Sandybridge",
               PYTHONPATH=str(Path(uniclothdiff.__file__).parents[1]))
    subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path / "job.pkl"), str(tmp_path / "out.pkl")],
                   env=env, check=True, timeout=120)
    _assert_identical(here, pickle.loads((tmp_path / "out.pkl").read_bytes()))
