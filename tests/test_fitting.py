"""DPM and DDM objectives, predictions and rollouts; the train stages' saved models load back exactly."""
import numpy as np
import pytest
import torch

from uniclothdiff.assets import build_template
from uniclothdiff.config import NetParams, SquareSpec
from helpers import PLAIN_PRIOR

from uniclothdiff.data.datasets import DynamicsPrior, DynamicsStats, PerceptionStats
from uniclothdiff.models.networks import DynamicsNet, PerceptionNet, build_preset_net
from uniclothdiff.models.predictors import Diffusion, DynamicsPredictor, PerceptionPredictor, Regression
from uniclothdiff.registry import KINDS


@pytest.fixture(scope="module")
def template():
    return build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)



# A short recipe for the toy models of these tests (the study's comes from params.yaml).
RECIPE = dict(steps=20, schedule="cosine", prediction="eps", weighting="uniform", sample_steps=4, eta=0.0)


def _objective(variant, **recipe):
    """The variant's objective: the test recipe, or the regression loss (mse)."""
    return {"diffusion": lambda: Diffusion(**{**RECIPE, **recipe}), "regression": lambda: Regression("mse")}[variant]()


def _ddm(template, variant="diffusion", **recipe):
    torch.manual_seed(0)  # building a network draws from the global RNG
    net = build_preset_net(DynamicsNet, "ddm", NetParams(preset="tiny", overrides={}), template,
                           {"n_history": 3, "n_future": 5})
    stats = DynamicsStats(np.zeros(3), np.full(3, 0.01), np.full(3, 0.02), 0.05)
    return DynamicsPredictor(net, _objective(variant, **recipe), stats, hand_radius_m=0.0, prior=PLAIN_PRIOR,
                             history_noise_m=0.0)


def _dpm(template, variant="diffusion"):
    torch.manual_seed(0)
    net = build_preset_net(PerceptionNet, "dpm", NetParams(preset="tiny", overrides={}), template)
    return PerceptionPredictor(net, _objective(variant), PerceptionStats(0.05))


def _ddm_batch(template, b=2):
    g = torch.Generator().manual_seed(0)
    v = template.n_vertices
    return {"history": torch.randn(b, 3, v, 3, generator=g), "grasp_mask": (torch.rand(b, v, generator=g) > 0.9).float(),
            "actions": torch.randn(b, 5, 3, generator=g), "target": torch.randn(b, 5, v, 3, generator=g)}


def _dpm_batch(template, b=2):
    g = torch.Generator().manual_seed(0)
    return {"points": torch.randn(b, 64, 3, generator=g), "target": torch.randn(b, template.n_vertices, 3, generator=g)}


def _overfit(pred, batch):
    opt = torch.optim.Adam(pred.net.parameters(), lr=1e-2)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, 400)
    losses = []
    for _ in range(400):
        # The same timesteps and noise every step: one fixed batch of the objective.
        loss = pred.loss(pred.net, batch, torch.Generator().manual_seed(1))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
    return losses


@pytest.mark.parametrize("kind", ["dpm", "ddm"])
@pytest.mark.parametrize("variant", ["diffusion", "regression"])
def test_each_model_overfits_one_batch(template, kind, variant):
    pred = (_dpm if kind == "dpm" else _ddm)(template, variant)
    losses = _overfit(pred, (_dpm_batch if kind == "dpm" else _ddm_batch)(template))
    assert losses[-1] < losses[0] / 10


@pytest.mark.parametrize("recipe", [{"prediction": "x0"}, {"prediction": "v"}, {"weighting": "min_snr"},
                                    {"prediction": "x0", "weighting": "min_snr"}, {"schedule": "scaled_linear"}])
def test_each_diffusion_recipe_option_overfits_one_batch(template, recipe):
    losses = _overfit(_ddm(template, **recipe), _ddm_batch(template))
    assert losses[-1] < losses[0] / 10, (recipe, losses[0], losses[-1])


def _trained_regression(template):
    """A regression DDM moved off its zero initialisation, so that its predictions depend on the inputs."""
    pred = _ddm(template, "regression")
    with torch.no_grad():
        for p in pred.net.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
    return pred


def test_a_rollout_over_any_horizon_gives_the_same_first_steps(template):
    # Windows never hold invented actions: the last one holds the actions that remain, and the causal
    # network predicts them as the longer window would, so horizon 7 is the first 7 steps of horizon 10.
    pred = _trained_regression(template)
    g = torch.Generator().manual_seed(3)
    hist = torch.rand(2, 3, template.n_vertices, 3, generator=g)
    acts = 0.02 * torch.randn(2, 10, 3, generator=g)
    grasp = torch.zeros(2, 10, dtype=torch.long)
    long = pred.rollout(hist, grasp, acts)
    for horizon in (3, 7):
        torch.testing.assert_close(pred.rollout(hist, grasp[:, :horizon], acts[:, :horizon]), long[:, :, :horizon],
                                   atol=1e-5, rtol=0)


def test_grasped_vertices_follow_the_action_and_a_release_frees_them(template):
    pred = _trained_regression(template)
    hist = torch.rand(1, 3, template.n_vertices, 3)
    acts = torch.tensor([[[0.03, 0.0, 0.01]] * 5])
    grasp = torch.tensor([[4, 4, 4, -1, -1]])
    out = pred.predict(hist, grasp, acts)[0, 0]
    steps = out[:, 4] - torch.cat([hist[0, -1:, 4], out[:-1, 4]])
    torch.testing.assert_close(steps[:3], acts[0, :3])
    assert not torch.allclose(steps[3:], acts[0, 3:])


def test_a_residual_model_starts_from_constant_velocity(template):
    import dataclasses

    pred = _ddm(template, "regression")  # zero output at initialisation
    pred.prior = dataclasses.replace(PLAIN_PRIOR, residual_velocity=True)
    hist = torch.rand(1, 3, template.n_vertices, 3)
    step = hist[:, -1] - hist[:, -2]
    out = pred.predict(hist, [-1], torch.zeros(1, 5, 3))[0, 0]
    expect = hist[0, -1] + torch.arange(1, 6)[:, None, None] * step
    torch.testing.assert_close(out, expect, atol=1e-5, rtol=0)


def test_a_window_carries_the_grasp_of_every_future_step(template):
    from uniclothdiff.data.datasets import DynamicsWindows
    from uniclothdiff.data.episodes import Episode

    v, steps = template.n_vertices, 8
    pos = np.repeat(template.vertices[None].astype(np.float32), steps + 1, axis=0)
    pos += np.linspace(0, 0.05, steps + 1, dtype=np.float32)[:, None, None]
    grasp = np.array([2, 2, 2, 2, -1, 7, 7, 7])  # released, then a regrasp inside the window
    ep = Episode(pos, np.full((steps, 3), 0.01, np.float32), grasp, pos[:, 0], np.zeros((steps + 1, 1, 11)),
                 "cloth", 0, 0, "directional", "train")
    ds = DynamicsWindows([ep], history=3, future=5, prior=PLAIN_PRIOR)
    mask = ds[0]["grasp_mask"]  # steps 2..6: grasp 2, 2, -1, 7, 7
    assert mask.shape == (5, v)
    assert [int(m.argmax()) if m.any() else -1 for m in mask] == [2, 2, -1, 7, 7]
    # Heights stay absolute (x-y centred only), so the window knows how high the cloth is.
    np.testing.assert_allclose(ds[0]["history"][-1, :, 2].mean() * ds.stats.pos_scale, pos[2, :, 2].mean(),
                               atol=1e-5)


def test_a_ddm_prediction_sums_displacements_onto_the_last_frame(template):
    hist = torch.rand(2, 3, template.n_vertices, 3)
    out = _ddm(template).predict(hist, [0, -1], torch.zeros(2, 5, 3), samples=3,
                                 generator=torch.Generator().manual_seed(0))
    assert out.shape == (3, 2, 5, template.n_vertices, 3) and torch.isfinite(out).all()
    # The regression network outputs zero at initialisation: the cloth moves by the mean (zero) step.
    reg = _ddm(template, "regression").predict(hist, [0, -1], torch.zeros(2, 5, 3))
    assert reg.shape == (1, 2, 5, template.n_vertices, 3)
    torch.testing.assert_close(reg, hist[None, :, -1:].expand_as(reg), atol=1e-5, rtol=0)


@pytest.mark.parametrize("commit", [1, 3, 5])
def test_a_rollout_covers_any_horizon_by_committing_k_steps_at_a_time(template, commit):
    pred = _ddm(template, "regression")
    calls = []
    real = pred.predict
    pred.predict = lambda *a, **k: calls.append(1) or real(*a, **k)
    hist = torch.rand(1, 3, template.n_vertices, 3)
    out = pred.rollout(hist, torch.zeros(1, 12, dtype=torch.long), torch.zeros(1, 12, 3), commit=commit, samples=2)
    assert out.shape == (2, 1, 12, template.n_vertices, 3)
    assert len(calls) == int(np.ceil(12 / commit)) * 1
    with pytest.raises(ValueError, match="commit = 6"):
        pred.rollout(hist, torch.zeros(1, 12, dtype=torch.long), torch.zeros(1, 12, 3), commit=6)


def test_a_dpm_prediction_is_in_the_world_frame_of_the_cloud(template):
    pts = torch.rand(2, 64, 3) + torch.tensor([1.0, 2.0, 0.0])
    out = _dpm(template).predict(pts, samples=2, generator=torch.Generator().manual_seed(0))
    assert out.shape == (2, 2, template.n_vertices, 3) and torch.isfinite(out).all()
    # Untrained regression: every vertex at the cloud's centroid (zero normalised output).
    reg = _dpm(template, "regression").predict(pts)
    torch.testing.assert_close(reg, pts.mean(dim=1)[None, :, None].expand_as(reg), atol=1e-5, rtol=0)


def test_unknown_size_overrides_are_one_line_errors(template):
    from uniclothdiff.config import ConfigError

    with pytest.raises(ConfigError, match="ddm.net.overrides.width: unknown size"):
        build_preset_net(DynamicsNet, "ddm", NetParams(preset="tiny", overrides={"width": 3}), template)


def _stats(kind):
    return (PerceptionStats(0.05) if KINDS[kind].perception else
            DynamicsStats(np.full(3, 1e-3), np.full(3, 0.01), np.full(3, 0.02), 0.05))


@pytest.mark.parametrize("kind", list(KINDS))
def test_the_study_seed_draws_every_models_initial_weights(template, kind):
    from helpers import tiny_params_dict

    from uniclothdiff.config import parse_params
    from uniclothdiff.train.fitting import initial_net

    def weights(seed, garment="cloth", variant="regression", before=123):
        params = parse_params({**tiny_params_dict(), "seed": seed})
        torch.manual_seed(before)
        return [p.detach().clone() for p in initial_net(params, kind, garment, variant, template, _stats(kind))
                .parameters()]

    def same(a, b):
        return all(torch.equal(x, y) for x, y in zip(a, b))

    a = weights(1)
    assert same(a, weights(1, before=7))  # the same seed: the same initial weights, whatever came before
    assert not same(a, weights(2))  # another study seed: other initial weights
    assert not same(a, weights(1, garment="tshirt"))  # each model its own draw
    if KINDS[kind].variants:
        assert not same(a, weights(1, variant="diffusion"))


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_saved_model_loads_back_with_identical_predictions(template, tmp_path, kind):
    from helpers import tiny_params_dict

    from uniclothdiff.config import parse_params
    from uniclothdiff.train.saved import load_predictor, make_net, make_predictor, model_config, save_model

    params = parse_params(tiny_params_dict())
    stats = _stats(kind)
    config = model_config(params, kind, "cloth", "regression", template, 0.0)
    net = make_net(kind, config["net"], template, stats, init_seed=0)
    with torch.no_grad():  # non-zero weights everywhere, so that a lost tensor would show
        for p in net.parameters():
            p.add_(0.01 * torch.randn_like(p))
    before = make_predictor(net, stats, config)
    save_model(tmp_path / "m", net, config, stats)
    after = load_predictor(tmp_path / "m", template)
    assert after.config == config
    if KINDS[kind].perception:
        pts = torch.rand(2, 64, 3)
        torch.testing.assert_close(after.predict(pts), before.predict(pts), rtol=0, atol=0)
    else:
        hist = torch.rand(2, 2, template.n_vertices, 3) * 0.1  # tiny params: two history frames
        acts = torch.full((2, 4, 3), 0.01)
        grasp = torch.zeros(2, 4, dtype=torch.long)
        torch.testing.assert_close(after.rollout(hist, grasp, acts), before.rollout(hist, grasp, acts), rtol=0, atol=0)
    wrong = build_template("cloth", SquareSpec(kind="square", resolution=5, side_m=0.2), 4, 1e3, 1e-3, 0)
    with pytest.raises(ValueError, match="vertices"):
        load_predictor(tmp_path / "m", wrong)


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_saved_model_is_rebuilt_from_its_json_alone(template, tmp_path, kind):
    """Every field a loaded model uses comes from its saved JSON: a field missing from it is an error,
    never a default (which could disagree with the params the model was trained with)."""
    import json

    from helpers import tiny_params_dict

    from uniclothdiff.config import parse_params
    from uniclothdiff.train.saved import load_predictor, make_net, model_config, save_model

    params = parse_params(tiny_params_dict())
    config = model_config(params, kind, "cloth", KINDS[kind].train_variants[0], template, 0.0)
    save_model(tmp_path / "m", make_net(kind, config["net"], template, _stats(kind), 0), config, _stats(kind))
    load_predictor(tmp_path / "m", template)
    saved = json.loads((tmp_path / "m" / "model.json").read_text())

    def paths(d, at=()):
        for k, v in d.items():
            yield at + (k,)
            if isinstance(v, dict) and v:
                yield from paths(v, at + (k,))

    # Not read back: the garment (provenance), a null recipe, the variant of a kind with one objective, the
    # grasp's hand radius of a perception model and the GNN's training rollout length (kept for the record).
    unread = {("config", "garment"), ("config", "diffusion"), ("config", "net", "rollout_steps")}
    unread |= {("config", "hand_radius_m")} if KINDS[kind].perception else set()
    unread |= set() if KINDS[kind].variants else {("config", "variant")}
    for path in paths(saved["config"], ("config",)):
        if path in unread:
            continue
        cut = json.loads(json.dumps(saved))
        node = cut
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]
        (tmp_path / "m" / "model.json").write_text(json.dumps(cut))
        with pytest.raises((KeyError, TypeError, ValueError)):
            load_predictor(tmp_path / "m", template)
            pytest.fail(f"loaded without {'.'.join(path)}")
    (tmp_path / "m" / "model.json").write_text(json.dumps(saved))


@pytest.mark.parametrize("kind", ["dpm", "ddm"])
def test_the_regression_variant_reads_its_own_loss_and_saves_no_diffusion_recipe(template, tmp_path, kind):
    from helpers import tiny_params_dict

    from uniclothdiff.config import parse_params
    from uniclothdiff.models.predictors import objective_of
    from uniclothdiff.train.saved import load_predictor, make_predictor, model_config, save_model

    params = parse_params(tiny_params_dict())
    pred = (_dpm if kind == "dpm" else _ddm)(template, "regression")
    config = model_config(params, kind, "cloth", "regression", template, 0.0)
    config["net"].update({"n_history": 3, "n_future": 5} if kind == "ddm" else {})  # as _ddm's network
    if kind == "ddm":
        pred.prior = DynamicsPrior.from_section(config["net"]["prior"])  # the prior the saved model will carry
    batch = (_dpm_batch if kind == "dpm" else _ddm_batch)(template)
    mse, l1 = (make_predictor(pred.net, pred.stats, {**config, "regression": {"loss": name}}) for name in ("mse", "l1"))
    out = pred.loss(pred.net, batch)  # the regression output for zero input noise, against the target
    assert torch.isclose(mse.loss(pred.net, batch), out)
    assert not torch.isclose(l1.loss(pred.net, batch), out)
    save_model(tmp_path / "m", pred.net, {**config, "regression": {"loss": "l1"}}, pred.stats)
    loaded = load_predictor(tmp_path / "m", template)
    assert loaded.config["diffusion"] is None and loaded.config["regression"] == {"loss": "l1"}
    assert torch.isclose(loaded.loss(loaded.net, batch), l1.loss(pred.net, batch))
    with pytest.raises(ValueError, match="regression loss = 'huber'"):
        Regression("huber")
    with pytest.raises(ValueError, match="variant = 'ema'"):
        objective_of({**config, "variant": "ema"})


def test_a_training_steps_flops_are_its_matmuls_forward_and_backward():
    """fitting.step_flops: for y = x W (no bias) on B items, forward 2*B*in*out and the weight's gradient as
    many again (the input needs none), counted on one item and scaled to the batch; the network and
    torch's global RNG are untouched."""
    from uniclothdiff.train.fitting import step_flops

    net = torch.nn.Linear(4, 3, bias=False)
    data = [{"x": torch.randn(4), "y": torch.randn(3)} for _ in range(6)]

    def loss(n, batch, gen):
        return ((n(batch["x"]) - batch["y"]) ** 2).mean() + 0 * torch.rand(1, generator=gen)

    before, state = torch.random.get_rng_state(), {k: v.clone() for k, v in net.state_dict().items()}
    assert step_flops(net, data, loss, 4, seed=0) == 2 * (2 * 4 * 4 * 3)
    assert step_flops(net, data, loss, 12, seed=0) == 2 * (2 * 12 * 4 * 3)  # counted on one item, scaled
    assert torch.equal(torch.random.get_rng_state(), before) and net.weight.grad is None
    assert all(torch.equal(v, state[k]) for k, v in net.state_dict().items())
