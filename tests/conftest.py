"""Shared fixtures: small templates and params built in memory."""
import pytest
from helpers import default_params_dict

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
