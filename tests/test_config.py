"""Bad params: a one-line error naming the key, the value and what is allowed; nothing written."""
import copy
import re

import pytest
import yaml

from uniclothdiff.cli import main
from pydantic import BaseModel

from uniclothdiff.config import ConfigError, Params, TrainingParams, load_params, parse_params
from uniclothdiff.registry import KINDS

from helpers import ROOT, default_params_dict


def _set(d, dotted, value):
    *path, last = dotted.split(".")
    for p in path:
        d = d[p]
    if value is _DELETE:
        del d[last]
    else:
        d[last] = value


class _Delete:
    """Marks a key to delete; its repr is the same in every process (pytest-xdist compares test ids)."""

    def __repr__(self):
        return "<deleted>"


_DELETE = _Delete()

BAD = [
    ("simulate.episodes", -3, "greater than or equal to 1"),
    ("simulate.episodes", "many", "valid integer"),
    ("simulate.dt_s", 0.5, "less than or equal to 0.05"),
    ("simulate.episdoes", 4, "unknown key"),
    ("simulate.friction", -0.1, "greater than or equal to 0"),
    ("simulate.steps_min", 40, "steps_min = 40 must be <= steps_max = 15"),
    ("simulate.action_max_m", 0.01, "action_min_m = 0.02 must be <= action_max_m = 0.01"),
    ("simulate.embodiment", "tentacle", "'gripper' or 'hand'"),
    ("simulate.strategy_mix", {"directional": 0, "lift_relocate": 0, "pair_fold": 0}, "at least one strategy"),
    ("assets.specs.cloth.resolution", 2, "greater than or equal to 3"),
    ("assets.specs.cloth.kind", "circle", "does not match any of the expected tags"),
    ("assets.specs.tshirt.neck_width_m", 0.9, "must be below body_width_m"),
    ("assets.n_patches", 0, "greater than or equal to 1"),
    ("garments", ["cloth", "sock"], "garment 'sock' has no entry in assets.specs"),
    ("garments", [], "at least 1 item"),
    ("seed", -1, "greater than or equal to 0"),
    ("compute.workers", 0, "greater than or equal to 1"),
    ("simulate.drop_height_m", [0.3, 0.1], "0.001 <= low <= high <= 2.0"),
    ("fuse.dropout", [0.3, 0.1], "dropout = [0.3, 0.1] must satisfy"),
    ("fuse.camera", "kinect", "'d435' or 'l515'"),
    ("fuse.cameras", 0, "greater than or equal to 1"),
    ("fuse.occlusion", {"self": 0, "external": 0, "combined": 0}, "at least one occlusion weight"),
    ("assets", _DELETE, "required key is missing"),
    ("gnn.topk", 0, "greater than or equal to 1"),
    ("evaluate.horizon", {"cloth": 0}, "horizon.cloth = 0 must be in [1, 10000]"),
    ("plan.elites", 99, "elites = 99 must be <= samples"),
    ("plan.tasks", {"cloth": ["juggle"]}, "plan.tasks.cloth.0 = 'juggle'"),
    ("plan.method", "random", "'cem' or 'mppi'"),
    ("ddm.lr", _DELETE, "required key is missing"),
    ("plan.tau", _DELETE, "required key is missing"),
    ("ddm.grad_accum", 3, "batch_size = 8 must be a multiple of grad_accum = 3"),
    ("training.lr", 0.5, "training.lr = 0.5 is used by no model"),
]


@pytest.mark.parametrize("key,value,expect", BAD, ids=[f"{k}={v!r}"[:40] for k, v, _ in BAD])
def test_a_bad_param_is_a_one_line_error_naming_it_and_nothing_is_written(tmp_path, capsys, key, value, expect):
    d = default_params_dict()
    _set(d, key, value if value is _DELETE else copy.deepcopy(value))
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(d))
    out = tmp_path / "out"
    rc = main(["simulate", "--garment", "cloth", "--params", str(params), "--assets", str(tmp_path / "assets"),
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert expect in err
    assert key.split(".")[-1] in err or key == "garments"
    assert not out.exists()


def test_the_assets_stage_validates_before_writing(tmp_path, capsys):
    d = default_params_dict()
    d["assets"]["specs"]["cloth"] = {"kind": "mesh", "path": str(tmp_path / "missing.obj"), "target_vertices": None,
                                     "scale": 1.0, "resample": "remesh"}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(d))
    out = tmp_path / "assets"
    assert main(["assets", "--params", str(tmp_path / "params.yaml"), "--out", str(out)]) == 2
    assert "assets.specs.cloth.path" in capsys.readouterr().err
    assert not out.exists()


def test_not_yaml_and_missing_files_are_one_line_errors(tmp_path):
    bad = tmp_path / "p.yaml"
    bad.write_text("seed: [1,\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_params(bad)
    with pytest.raises(ConfigError, match="file not found"):
        load_params(tmp_path / "nope.yaml")


def test_the_default_and_paper_params_are_valid():
    default = load_params(ROOT / "params.yaml")
    paper = load_params(ROOT / "params" / "paper.yaml")
    assert default.assets.specs["cloth"].resolution == 25
    assert paper.assets.specs["cloth"].resolution == 50
    assert (paper.simulate.steps_min, paper.simulate.steps_max) == (15, 35)


def test_the_repro_profile_meets_the_reproduction_floors_and_keeps_the_default_models():
    from uniclothdiff.sim.stage import test_indices

    default, repro = load_params(ROOT / "params.yaml"), load_params(ROOT / "params" / "repro.yaml")
    sim = repro.simulate
    assert len(test_indices(sim.episodes, sim.test_fraction)) >= 50  # held-out episodes per garment
    assert len(test_indices(sim.perception_states, sim.test_fraction)) >= 100  # held-out observations
    for g in ("cloth", "tshirt"):  # the horizon fits the shortest episode after the history frames
        assert repro.evaluate.horizon[g] >= 15
        assert sim.steps_min - (repro.ddm.history - 1) >= repro.evaluate.horizon[g]
    train_eps = lambda s: s.episodes - len(test_indices(s.episodes, s.test_fraction))  # noqa: E731
    mean_steps = lambda s: (s.steps_min + s.steps_max) / 2  # noqa: E731
    ratio = train_eps(sim) * mean_steps(sim) / (train_eps(default.simulate) * mean_steps(default.simulate))
    assert ratio >= 5  # of the order of 10x the default's training transitions
    assert repro.plan.variant_trials >= 10
    assert (repro.assets, repro.dpm.net, repro.ddm.net) == (default.assets, default.dpm.net, default.ddm.net)
    sensor = lambda p: p.fuse.model_dump(exclude={"observations_per_shard"})  # noqa: E731 (sharding only)
    assert sensor(repro) == sensor(default)
    assert repro.garments == default.garments


def test_every_section_rejects_unknown_keys():
    for section in ("compute", "assets", "simulate", "fuse"):
        d = default_params_dict()
        d[section]["bogus"] = 1
        with pytest.raises(ConfigError, match=rf"{section}\.bogus = 1: unknown key"):
            parse_params(d)


def _sections(model: type[BaseModel], seen: set) -> None:
    """Every schema class reachable from model (sub-sections, garment specs)."""
    import typing

    seen.add(model)
    for f in model.model_fields.values():
        todo = [f.annotation]
        while todo:
            t = todo.pop()
            if isinstance(t, type) and issubclass(t, BaseModel) and t not in seen:
                _sections(t, seen)
            todo += list(typing.get_args(t))


def test_params_files_are_the_one_source_of_values_the_schema_has_no_defaults():
    seen: set = set()
    _sections(Params, seen)
    assert len(seen) > 15
    with_default = [f"{m.__name__}.{k}" for m in seen for k, f in m.model_fields.items() if not f.is_required()]
    assert with_default == []


def test_the_training_block_is_written_once_and_every_model_merges_it():
    text = (ROOT / "params.yaml").read_text()
    assert text.count("\n  <<: *train\n") == len(KINDS) and "\ntraining: &train" in text
    for f in ("params.yaml", "params/paper.yaml", "params/repro.yaml"):
        p = load_params(ROOT / f)
        for kind in KINDS:  # a section holds the shared keys it does not override
            assert set(TrainingParams.model_fields) <= set(type(getattr(p, kind)).model_fields)
    default = load_params(ROOT / "params.yaml")
    assert all(getattr(default, kind).lr == default.training.lr for kind in KINDS)
    paper = load_params(ROOT / "params" / "paper.yaml")
    assert (paper.ddm.grad_accum, paper.gnn.grad_accum, paper.gnn.lr) == (8, 1, 1e-4)  # per-model overrides


def test_mid_manipulation_frames_need_one_validation_split_of_the_episodes():
    """fuse.manipulation_frames trains the perception models on training episodes: every model must split
    them alike (one val_fraction), or a dynamics validation episode would have trained the DPM."""
    d = default_params_dict()
    d["dpm"]["val_fraction"] = 0.2
    d["fuse"]["manipulation_frames"] = 2
    with pytest.raises(ConfigError, match=r"fuse.manipulation_frames = 2 needs one val_fraction.*dpm.val_fraction = 0.2"):
        parse_params(d)
    d["fuse"]["manipulation_frames"] = {"cloth": 0, "tshirt": 1}  # one garment's frames are enough to need it
    with pytest.raises(ConfigError, match=r"needs one val_fraction"):
        parse_params(d)
    d["fuse"]["manipulation_frames"] = 0
    assert parse_params(d).dpm.val_fraction == 0.2


def test_mid_manipulation_frames_are_one_count_or_one_per_garment():
    d = default_params_dict()
    d["fuse"]["manipulation_frames"] = {"cloth": 2, "tshirt": 0}
    fuse = parse_params(d).fuse
    assert (fuse.manipulation_frames_of("cloth"), fuse.manipulation_frames_of("tshirt")) == (2, 0)
    d["fuse"]["manipulation_frames"] = 3
    assert parse_params(d).fuse.manipulation_frames_of("tshirt") == 3
    d["fuse"]["manipulation_frames"] = {"cloth": 2}
    with pytest.raises(ConfigError, match=r"manipulation_frames has no entry for garment 'tshirt'"):
        parse_params(d)
    for bad, named in (({"cloth": 2, "tshirt": 101}, "manipulation_frames.tshirt = 101"),
                       ({"cloth": 2.5, "tshirt": 0}, "manipulation_frames.cloth = 2.5"),
                       (True, "manipulation_frames = True")):
        d["fuse"]["manipulation_frames"] = bad
        with pytest.raises(ConfigError, match=re.escape(named) + r" must be an integer in \[0, 100\]") as err:
            parse_params(d)
        assert "\n" not in str(err.value)


def test_track_steps_run_fewer_sampler_steps_than_an_estimate_made_alone_and_at_least_two():
    """The sampler runs min(sample_steps, steps) steps and its last is at t = 0: one tracked step would keep
    the previous estimate whatever the cloud."""
    d = default_params_dict()
    for k in (1, 10):
        d["dpm"]["track_steps"] = k
        with pytest.raises(ConfigError, match=rf"track_steps = {k} must be 0 or in \[2, 9\]") as err:
            parse_params(d)
        assert "\n" not in str(err.value)
    d["dpm"]["diffusion"].update(steps=4, sample_steps=10)  # the sampler runs 4
    d["dpm"]["track_steps"] = 4
    with pytest.raises(ConfigError, match=r"track_steps = 4 must be 0 or in \[2, 3\]"):
        parse_params(d)
    d["dpm"]["track_steps"] = -1
    with pytest.raises(ConfigError, match=r"track_steps"):
        parse_params(d)
    for k in (0, 3):
        d["dpm"]["track_steps"] = k
        assert parse_params(d).dpm.track_steps == k
