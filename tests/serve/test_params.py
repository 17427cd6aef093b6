"""The deploy params section: every field validated, a bad value is one line naming it."""
import copy

import pytest
from helpers import default_params_dict

from uniclothdiff.config import ConfigError, parse_params

BAD = [
    ({"max_points": 0}, "deploy.max_points = 0: Input should be greater than or equal to 16"),
    ({"min_points": 500, "max_points": 100}, "min_points = 500 must be <= max_points = 100"),
    ({"max_body_bytes": 10}, "deploy.max_body_bytes = 10"),
    ({"workspace_min_m": [0.0, 0.0, 0.0], "workspace_max_m": [1.0, 0.0, 1.0]}, "must be below workspace_max_m"),
    ({"floor_m": 2.0}, "floor_m = 2.0 must lie within the workspace heights"),
    ({"scale_range": [1.1, 1.3]}, "scale_range = [1.1, 1.3] must contain 1.0"),
    ({"icp_max_distance_m": 0.0}, "deploy.icp_max_distance_m = 0.0"),
    ({"max_pending": "many"}, "deploy.max_pending = 'many'"),
    ({"port": 8000}, "deploy.port = 8000: unknown key"),
]


@pytest.mark.parametrize("change, expect", BAD, ids=[next(iter(c)) for c, _ in BAD])
def test_a_bad_deploy_param_is_a_one_line_error_naming_it(change, expect):
    d = copy.deepcopy(default_params_dict())
    d["deploy"].update(change)
    with pytest.raises(ConfigError) as err:
        parse_params(d, "params.yaml")
    assert expect in str(err.value) and "\n" not in str(err.value)


def test_the_shipped_params_hold_a_valid_deploy_section():
    from helpers import ROOT

    from uniclothdiff.config import load_params

    for f in ("params.yaml", "params/paper.yaml", "params/repro.yaml"):
        d = load_params(ROOT / f).deploy
        assert d.max_points >= 10_000 and d.workspace_min_m[2] <= d.floor_m


def test_the_default_budget_must_lie_within_the_caps_to_build_a_bundle(study, tmp_path):
    from serve_helpers import tiny_deploy_params_dict

    from uniclothdiff.serve.bundle import BundleError, build_bundle

    d = tiny_deploy_params_dict()
    d["plan"]["samples"] = 40  # the study itself may plan with more; the service's caps must cover it
    params = parse_params(d)
    with pytest.raises(BundleError, match="plan.samples = 40 exceeds deploy.max_samples = 32"):
        build_bundle(params, study.models, study.assets, tmp_path / "b")
