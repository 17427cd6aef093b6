"""Scale + ICP: a mis-scaled, turned and shifted estimate is fitted back onto its cloud; a right one stays."""
import numpy as np
import pytest

from uniclothdiff.serve.alignment import AlignConfig, align_to_cloud, cloud_distance_m



def _config(**kw) -> AlignConfig:
    """The tests' alignment: the shipped deploy params' values (params.yaml), changed by kw."""
    from helpers import default_params_dict

    from uniclothdiff.config import parse_params

    return AlignConfig(**{**vars(AlignConfig.from_params(parse_params(default_params_dict()).deploy)), **kw})

def _sheet(n=21, side=0.3):
    s = np.linspace(-side / 2, side / 2, n)
    x, y = np.meshgrid(s, s, indexing="ij")
    z = 0.03 * np.sin(3 * x) * np.cos(2 * y) + 0.02 * x  # a wrinkled, asymmetric sheet
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def _rot_z(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def _cloud(truth, seen=1.0, seed=0):
    """A noisy cloud over the sheet (between its vertices too), the first `seen` share along x only."""
    rng = np.random.default_rng(seed)
    dense = truth[rng.integers(0, len(truth), 4000)] + rng.normal(0, 0.001, (4000, 3))
    dense += rng.uniform(-0.007, 0.007, dense.shape) * [1, 1, 0]
    return dense[dense[:, 0] <= np.quantile(dense[:, 0], seen)]


def _error(a, b):
    return np.linalg.norm(a - b, axis=1).mean()


@pytest.mark.parametrize("scale, degrees, shift", [(1.1, 6, [0.01, -0.008, 0.004]), (0.92, -4, [0.0, 0.01, 0.0])])
def test_scale_rotation_and_shift_are_recovered(scale, degrees, shift):
    truth = _sheet()
    c = truth.mean(axis=0)
    estimate = (truth - c) * scale @ _rot_z(degrees).T + c + shift
    out, info = align_to_cloud(estimate, _cloud(truth), _config(iterations=50))
    assert info["applied"] and info["scale"] == pytest.approx(1 / scale, rel=0.04)
    assert 0 < info["rotation_deg"] < 2 * abs(degrees) and not info["rotation_refused"]
    assert _error(out, truth) < 0.5 * _error(estimate, truth) and _error(out, truth) < 0.008
    assert info["cloud_distance_after_m"] < info["cloud_distance_before_m"]


def test_a_right_estimate_of_a_partly_seen_cloth_is_left_alone():
    truth = _sheet()
    out, info = align_to_cloud(truth, _cloud(truth, seen=0.66), _config())
    assert not info["applied"] and info["scale"] == 1.0
    np.testing.assert_array_equal(out, truth)


def test_the_scale_is_clamped_and_large_rotations_are_refused():
    truth = _sheet()
    c = truth.mean(axis=0)
    out, info = align_to_cloud((truth - c) * 0.5 + c, _cloud(truth), _config(scale_range=(0.8, 1.25)))
    assert info["scale"] == pytest.approx(1.25) and info["applied"]  # the ratio is ~2
    turned = (truth - c) @ _rot_z(40).T + c
    out, info = align_to_cloud(turned, _cloud(truth), _config(max_rotation_deg=0.5, max_distance_m=0.2))
    assert info["rotation_deg"] == 0.0
    assert cloud_distance_m(_cloud(truth), out) <= cloud_distance_m(_cloud(truth), turned) + 1e-12
