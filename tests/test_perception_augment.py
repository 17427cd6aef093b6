"""The DPM's training augmentation: seeded, consistent between cloud and mesh, ranged by the template's symmetry."""
import numpy as np
import pytest
import torch
import yaml

from uniclothdiff.assets import build_template
from uniclothdiff.config import ConfigError, SquareSpec, parse_params
from uniclothdiff.data.datasets import PerceptionAugment, augment_rotation_deg, z_symmetry_order
from uniclothdiff.kinds.dpm import augment as perception_augment

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def square():
    return build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)


def _pair(b=3, n=300, v=64):
    g = torch.Generator().manual_seed(0)
    points = torch.randn(b, n, 3, generator=g)
    target = points[:, :v] + 0.05 * torch.randn(b, v, 3, generator=g)  # a mesh near the cloud
    return {"points": points - points.mean(1, keepdim=True), "target": target - points.mean(1, keepdim=True)}


def _nearest_distance(batch):
    return (batch["target"][:, :, None] - batch["points"][:, None]).norm(dim=-1).min(dim=-1).values


def test_the_same_seed_draws_the_same_augmentation_and_another_seed_another():
    aug, batch = PerceptionAugment(15.0, 0.002, True), _pair()
    a, b = (aug(batch, 0.05, torch.Generator().manual_seed(7)) for _ in range(2))
    c = aug(batch, 0.05, torch.Generator().manual_seed(8))
    assert torch.equal(a["points"], b["points"]) and torch.equal(a["target"], b["target"])
    assert not torch.allclose(a["points"], c["points"])


def test_a_rotation_turns_cloud_and_mesh_together_about_the_cloud_centroid():
    batch = _pair()
    out = PerceptionAugment(30.0, 0.0, False)(batch, 0.05, torch.Generator().manual_seed(0))
    assert not torch.allclose(out["points"], batch["points"], atol=1e-3)  # it did turn
    assert torch.allclose(_nearest_distance(out), _nearest_distance(batch), atol=1e-5)
    assert torch.allclose(out["points"][..., 2], batch["points"][..., 2])  # about z
    assert torch.allclose(out["points"].mean(1), torch.zeros(3, 3), atol=1e-6)
    angle = torch.atan2(out["points"][..., 1], out["points"][..., 0]) - torch.atan2(batch["points"][..., 1],
                                                                                    batch["points"][..., 0])
    turn = torch.rad2deg(torch.remainder(angle + np.pi, 2 * np.pi) - np.pi)
    assert turn.abs().max() <= 30.0 + 1e-3


def _shift(out, batch):
    """The one translation per item that re-centring applied to the mesh (B, 1, 3)."""
    shift = out["target"] - batch["target"]
    assert torch.allclose(shift, shift[:, :1].expand_as(shift), atol=1e-6)
    assert torch.allclose(out["points"].mean(1), torch.zeros(len(shift), 3), atol=1e-6)
    return shift[:, :1]


def test_resampling_draws_stored_points_with_replacement_and_recentres_both():
    batch = _pair()
    out = PerceptionAugment(0.0, 0.0, True)(batch, 0.05, torch.Generator().manual_seed(0))
    back = out["points"] - _shift(out, batch)
    assert (back[:, :, None] - batch["points"][:, None]).norm(dim=-1).min(-1).values.max() < 1e-5
    assert len(torch.unique(out["points"][0], dim=0)) < batch["points"].shape[1]


def test_jitter_moves_each_point_by_gaussian_noise_of_jitter_m():
    batch = _pair(n=2000)
    out = PerceptionAugment(0.0, 0.002, False)(batch, 0.05, torch.Generator().manual_seed(0))
    noise = (out["points"] - _shift(out, batch) - batch["points"]) * 0.05  # metres
    assert abs(noise.std().item() - 0.002) < 0.0001


def test_a_dataset_without_augmentation_leaves_its_batches_as_they_are():
    from uniclothdiff.data.datasets import PerceptionPairs

    class Obs:
        points, positions = np.random.default_rng(0).normal(size=(2, 50, 3)).astype(np.float32)

    plain = PerceptionPairs([Obs()])
    batch = _pair()
    assert not plain.augment and plain.augment_batch(batch) is batch
    turned = PerceptionPairs([Obs()], augment=PerceptionAugment(10.0, 0.0, False))
    assert not torch.equal(turned.augment_batch(batch, torch.Generator().manual_seed(0))["points"], batch["points"])


def test_the_rotation_range_keeps_a_square_unambiguous_and_an_asymmetric_cloth_within_the_yaw_range(square):
    assert z_symmetry_order(square.vertices) == 4
    assert augment_rotation_deg(square.vertices, 30.0) == 15.0  # 30 + 15 stays inside the square's +-45
    assert augment_rotation_deg(square.vertices, 60.0) == 0.0  # no turn keeps +-60 unambiguous
    shirt_like = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0.5, 3, 0]], float)
    assert z_symmetry_order(shirt_like) == 1
    assert augment_rotation_deg(shirt_like, 30.0) == 30.0


def _params(**augment):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["dpm"]["augment"] = {**raw["dpm"].get("augment", {}), **augment}
    return parse_params(raw)


def test_params_give_the_augmentation_with_the_templates_range(square):
    on = perception_augment(_params(rotate_z=True, jitter_m=0.001, resample=True), square)
    assert on == PerceptionAugment(15.0, 0.001, True)
    assert perception_augment(_params(rotate_z=False, jitter_m=0.0, resample=False), square) == PerceptionAugment.none()


@pytest.mark.parametrize("bad, match", [({"jitter_m": -0.001}, r"dpm\.augment\.jitter_m = -0\.001"),
                                        ({"rotate_z": "sometimes"}, r"dpm\.augment\.rotate_z"),
                                        ({"bogus": 1}, r"dpm\.augment\.bogus = 1: unknown key")])
def test_bad_augment_params_are_one_line_config_errors(bad, match):
    with pytest.raises(ConfigError, match=match) as err:
        _params(**bad)
    assert "\n" not in str(err.value)


def test_training_with_augmentation_resumes_bitwise_exactly(square, tmp_path, monkeypatch):
    """The augmentation draws from the step's generator, so a run cut and resumed equals one straight run."""
    from uniclothdiff.config import NetParams
    from uniclothdiff.data.datasets import PerceptionPairs, PerceptionStats
    from uniclothdiff.models.networks import PerceptionNet, build_preset_net
    from uniclothdiff.models.predictors import Diffusion, PerceptionPredictor
    import train_helpers
    from uniclothdiff.train.loop import train

    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(0)

    class Obs:
        def __init__(self):
            self.positions = square.vertices + rng.normal(0, 0.01, square.vertices.shape).astype(np.float32)
            self.points = self.positions[rng.integers(0, len(self.positions), 128)]

    ds = PerceptionPairs([Obs() for _ in range(6)], augment=PerceptionAugment(15.0, 0.002, True))
    cfg = train_helpers.config(steps=4, batch_size=2, lr=3e-4, checkpoint_every=2, log_every=2, warmup_steps=1, seed=3)

    def run(out, stop_after=None):
        torch.manual_seed(0)
        net = build_preset_net(PerceptionNet, "dpm", NetParams(preset="tiny", overrides={}), square)
        recipe = Diffusion(steps=20, schedule="cosine", prediction="eps", weighting="uniform", sample_steps=10, eta=0.0)
        pred = PerceptionPredictor(net, recipe, PerceptionStats(0.05))
        loss = lambda n, batch, gen: pred.loss(n, ds.augment_batch(batch, gen), gen)  # noqa: E731
        return net, train(net, ds, loss, cfg, out, stop_after=stop_after)

    ref, _ = run(tmp_path / "ref")
    run(tmp_path / "cut", stop_after=2)
    net, res = run(tmp_path / "cut")
    assert res.resumed_from == 2
    assert all(torch.equal(a, b) for a, b in zip(ref.state_dict().values(), net.state_dict().values()))
