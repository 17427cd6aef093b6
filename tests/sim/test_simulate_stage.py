"""The simulate stage's output: seeded, worker-count independent, complete, readable."""
import numpy as np
import pytest
from helpers import tiny_params_dict

from uniclothdiff.assets import build_template, save_template
from uniclothdiff.config import parse_params
from uniclothdiff.data import read_episodes, read_manifest, read_perception_states
from uniclothdiff.sim.stage import simulate_garment


def _params(**compute):
    d = tiny_params_dict()
    d["compute"].update(compute)
    return parse_params(d)


@pytest.fixture(scope="module")
def tiny_template(tmp_path_factory):
    p = _params()
    a = p.assets
    t = build_template("cloth", a.specs["cloth"], a.n_patches, a.density_kg_m3, a.thickness_m, p.seed)
    path = tmp_path_factory.mktemp("assets") / "cloth.npz"
    save_template(t, path)
    return t, path


def _run(tmp_path, tiny_template, name, **compute):
    t, path = tiny_template
    out = tmp_path / name / "cloth"
    simulate_garment(_params(**compute), "cloth", t, path, out)
    return out


def _shards(out):
    m = read_manifest(out)
    return {name: (out / name).read_bytes() for name in m["sha256"]}, (out / "manifest.json").read_bytes()


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory, tiny_template):
    return _run(tmp_path_factory.mktemp("w1"), tiny_template, "one", workers=1)


def test_the_same_seed_gives_byte_identical_shards_with_1_and_2_workers(one_worker, tmp_path, tiny_template):
    two = _run(tmp_path, tiny_template, "two", workers=2)
    assert _shards(one_worker) == _shards(two)


def test_a_dask_cluster_gives_the_same_shards_as_the_local_run(one_worker, tmp_path, tiny_template):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = _run(tmp_path, tiny_template, "dask", dask_address=cluster.scheduler_address)
    assert _shards(one_worker) == _shards(dask)


def test_episodes_read_back_with_the_documented_shapes(one_worker, tiny_template):
    t, _ = tiny_template
    episodes = list(read_episodes(one_worker))
    assert len(episodes) == 4
    for ep in episodes:
        T = ep.n_steps
        assert 3 <= T <= 4
        assert ep.positions.shape == (T + 1, t.n_vertices, 3) and ep.positions.dtype == np.float32
        assert ep.actions.shape == (T, 3) and ep.grasp.shape == (T,)
        assert ep.rigid_geometry.shape[0] == T + 1 and ep.rigid_geometry.shape[2] == 11
        assert np.isfinite(ep.positions).all() and ep.positions[..., 2].min() > -1e-3
        moving = ep.grasp >= 0
        mags = np.linalg.norm(ep.actions[moving], axis=1)
        assert mags.max() <= 0.05 + 1e-6
        assert ep.garment == "cloth" and ep.split in ("train", "test")
    assert [ep.split for ep in episodes].count("test") == 1  # ceil(0.2 * 4)
    states = list(read_perception_states(one_worker))
    assert len(states) == 2 and states[0].positions.shape == (t.n_vertices, 3)


def test_the_manifest_counts_the_time_steps_and_those_halved(one_worker, tiny_template):
    p = _params().simulate
    c = read_manifest(one_worker)["counts"]
    settle = int(round(0.1 / p.dt_s))
    episode_steps = sum(settle + ep.n_steps * p.substeps for ep in read_episodes(one_worker))
    assert c["time_steps"] > episode_steps  # the perception states' steps come on top
    assert 0 <= c["time_steps_halved"] <= c["time_steps"]


def test_a_changed_shard_is_caught_by_the_manifest(one_worker, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(one_worker, copy)
    shard = next(copy.glob("episodes-*.npz"))
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="sha256 does not match"):
        list(read_episodes(copy))
