"""The fuse stage: observation shards from simulated states, seeded and complete."""
import numpy as np
import pytest
from helpers import tiny_params_dict

from uniclothdiff.assets import build_template, save_template
from uniclothdiff.config import parse_params
from uniclothdiff.data import read_observations
from uniclothdiff.data.episodes import read_episodes
from uniclothdiff.perception.stage import fuse_garment, manipulation_frames
from uniclothdiff.perception.figure import example_figure
from uniclothdiff.sim.stage import simulate_garment


def _params(**compute):
    d = tiny_params_dict()
    d["compute"].update(compute)
    d["fuse"].update(points=256, observations_per_shard=3, dynamics_first_frames=2, manipulation_frames=2)
    return parse_params(d)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    p = _params()
    a = p.assets
    t = build_template("cloth", a.specs["cloth"], a.n_patches, a.density_kg_m3, a.thickness_m, p.seed)
    root = tmp_path_factory.mktemp("fuse")
    save_template(t, root / "cloth.npz")
    simulate_garment(p, "cloth", t, root / "cloth.npz", root / "sim" / "cloth")
    return t, root


@pytest.fixture(scope="module")
def fused(simulated):
    t, root = simulated
    fuse_garment(_params(), "cloth", t, root / "sim" / "cloth", root / "one" / "cloth")
    return root / "one" / "cloth"


def test_every_perception_state_and_the_first_frames_of_every_episode_are_observed(fused, simulated):
    t, root = simulated
    obs = list(read_observations(fused))
    # 2 perception states + 2 first frames of every episode (training ones too: perceived-input training),
    # each observation carrying its episode's split.
    assert [o.source for o in obs].count("perception") == 2
    episodes = list(read_episodes(root / "sim" / "cloth"))
    assert {e.split for e in episodes} == {"train", "test"}
    assert [(o.index, o.frame, o.split) for o in obs if o.source == "episode"] == [
        (e.index, f, e.split) for e in episodes for f in (0, 1)]
    # Mid-manipulation frames: 2 inside every training episode, after its first frames, the last one its end.
    moving = [(o.index, o.frame) for o in obs if o.source == "manipulation"]
    assert moving == [(e.index, f) for e in episodes if e.split == "train"
                      for f in manipulation_frames(e.n_steps + 1, 2, 2)]
    assert moving and all(o.split == "train" for o in obs if o.source == "manipulation")
    last = {e.index: e.n_steps for e in episodes if e.split == "train"}
    assert all(f >= 2 for _, f in moving) and {i: max(f for j, f in moving if j == i) for i, _ in moving} == last
    for o in obs:
        assert o.points.shape == (256, 3) and o.points.dtype == np.float32
        assert o.positions.shape == (t.n_vertices, 3)
        assert o.occlusion in ("self", "external", "combined")
        assert o.cameras.shape == (4, 4, 4) and o.cameras_perturbed.shape == (4, 4, 4)
        assert 0.0 < o.visible_fraction <= 1.0
        # The fused cloud lies on the cloth: every point within a few cm of a vertex.
        d = np.linalg.norm(o.points[:, None] - o.positions[None], axis=2).min(axis=1)
        assert np.percentile(d, 95) < 0.03


def test_the_same_seed_gives_identical_shards_with_1_and_2_workers(fused, simulated, tmp_path):
    t, root = simulated
    fuse_garment(_params(workers=2), "cloth", t, root / "sim" / "cloth", tmp_path / "cloth")
    for f in sorted(fused.iterdir()):
        assert f.read_bytes() == (tmp_path / "cloth" / f.name).read_bytes(), f.name


def test_the_example_figure_is_written_from_a_saved_sample(fused, simulated, tmp_path):
    t, _ = simulated
    png = example_figure(fused, t, tmp_path / "fuse.png")
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_mid_manipulation_frames_spread_after_the_first_frames_to_the_end():
    assert manipulation_frames(11, 3, 2) == [7, 10]  # 10 steps: frames 3..10 after the first three
    assert manipulation_frames(11, 3, 1) == [10]
    assert manipulation_frames(5, 3, 4) == [3, 4]  # a short episode gives what it has, once each
    assert manipulation_frames(4, 3, 2) == [] and manipulation_frames(11, 3, 0) == []
