"""The seed streams keep the numbers the data was made with; the init stream follows the study seed.

The pinned draws were computed with the code before the streams moved to seeds.py (sim/episodes.py,
perception/stage.py, planning/trials.py, perception/ingest.py, serve/engine.py, training.py): a change
here changes simulate's, fuse's or plan's outputs.
"""
import numpy as np

from uniclothdiff import seeds


def _draw(rng) -> list[int]:
    return rng.integers(2**62, size=2).tolist()


def test_the_simulation_stream_is_the_one_the_data_was_made_with():
    from uniclothdiff.sim.episodes import item_rng

    assert _draw(item_rng(7, "cloth", "episode", 3, 1)) == [4349195305955203008, 1045851868592938312]
    assert _draw(item_rng(7, "long-sleeve", "perception", 0, 2)) == [3908713893934464625, 3484753186692595005]
    assert _draw(np.random.default_rng(seeds.simulation(7, "cloth", "episode", 3, 1))) == [4349195305955203008,
                                                                                           1045851868592938312]


def test_the_perception_stream_is_the_one_the_data_was_made_with():
    from uniclothdiff.perception.stage import State, _item_rng

    assert _draw(_item_rng(7, "cloth", State(None, None, "episode", 5, 2, "test"), 0)) == [1092116207834875323,
                                                                                           4261225920693641090]
    assert _draw(_item_rng(7, "tshirt", State(None, None, "perception", 4, -1, "train"), 3)) == [
        3642711800130357227, 3243950065764996585]


def test_the_planning_capture_serving_and_training_streams_keep_their_numbers():
    from uniclothdiff.planning.trials import TrialSpec, trial_rng
    from uniclothdiff.train.loop import derive_seed

    assert _draw(trial_rng(7, "cloth", TrialSpec("fold", 2, "self", "ddm", "dpm"), 0)) == [3586431951395321427,
                                                                                           2985668216199660226]
    assert _draw(trial_rng(7, "tshirt", TrialSpec("pull", 0, "self", "ddm", "dpm"), 1)) == [1401714666711792827,
                                                                                            3832436811932159135]
    assert _draw(np.random.default_rng(seeds.capture(7, 1))) == [3551648255961093939, 516173307700971387]
    assert [seeds.serving(7, "cloth", s, 2) for s in ("resample", "dpm")] == [3001969110, 529288810]
    assert [seeds.serving(7, "cloth", s) for s in ("dpm_spread", "planner", "ddm", "ddm_spread")] == [
        101084508, 2355676494, 2664293446, 2620504101]
    assert (derive_seed("order", 7, 2), derive_seed("torch", 7, 10, 0), derive_seed("noise", 7, 10, 3)) == (
        7683381920613536349, 4537785062655289324, 2756468502624282449)
    assert seeds.rollout(7, 3) == 10


def test_the_init_stream_differs_per_study_seed_and_model():
    a = seeds.init(0, "dpm", "cloth", "diffusion")
    assert a == seeds.init(0, "dpm", "cloth", "diffusion") and 0 <= a < 2**63
    others = [seeds.init(1, "dpm", "cloth", "diffusion"), seeds.init(0, "ddm", "cloth", "diffusion"),
              seeds.init(0, "dpm", "tshirt", "diffusion"), seeds.init(0, "dpm", "cloth", "regression")]
    assert len({a, *others}) == 5
