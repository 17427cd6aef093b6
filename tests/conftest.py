"""Shared fixtures: small templates and params built in memory."""
from pathlib import Path

import pytest
import yaml

from uniclothdiff.assets import build_template
from uniclothdiff.config import SquareSpec, ShirtSpec, parse_params

ROOT = Path(__file__).resolve().parents[1]


def default_params_dict() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def tiny_params_dict() -> dict:
    """The default params shrunk to a study that simulates in seconds."""
    d = default_params_dict()
    d["compute"]["workers"] = 1
    d["assets"]["specs"]["cloth"]["resolution"] = 12
    d["assets"]["specs"]["tshirt"]["resolution"] = 7
    d["assets"]["n_patches"] = 8
    d["simulate"].update(episodes=4, perception_states=2, episodes_per_shard=2, steps_min=3, steps_max=4,
                         settle_s=0.3)
    return d


@pytest.fixture(scope="session")
def cloth_template():
    return build_template("cloth", SquareSpec(kind="square", resolution=25, side_m=0.3), 16, 1e3, 1e-3, 0)


@pytest.fixture(scope="session")
def tshirt_template():
    return build_template("tshirt", ShirtSpec(kind="tshirt"), 16, 1e3, 1e-3, 0)


@pytest.fixture
def sim_params():
    return parse_params(default_params_dict()).simulate
