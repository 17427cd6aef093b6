"""What in a perceived history makes the learned dynamics lose to "nothing moves": the evaluate stage's
perceived-input dynamics table (same held-out cases, models, samples and seeds) with the DPM histories
changed one way at a time:

- raw: the DPM's estimate of every fused frame (the evaluate stage's input);
- projected: each estimate strain-projected (evaluation/projection.py, evaluate.projection_sweeps);
- last estimate repeated: every history frame set to the last estimate, so the history carries no velocity;
- true last state repeated: the same with the simulator's last state (no perception error, no velocity).

Prints, per variant, the history's MSE against the true history and its edges outside the plausible range,
every model's mean MSE over the horizon, and no motion / DDM with its paired bootstrap 95% interval over the
held-out episodes (above 1: the DDM beats "nothing moves"). The raw row is the evaluate stage's table but for
the DDM's samples, drawn in another order (the stage rolls out the ground-truth histories first). Read-only:
run in a study checkout after `dvc repro evaluate`:

    python benchmarks/perceived_histories.py [--params params.yaml] [--garment cloth]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from uniclothdiff.assets import load_template
from uniclothdiff.config import load_params
from uniclothdiff.data.episodes import read_episodes
from uniclothdiff.data.observations import read_observations
from uniclothdiff.data.cases import case_arrays, make_cases
from uniclothdiff.evaluation.dynamics import dynamics_table
from uniclothdiff.evaluation.plausibility import plausibility
from uniclothdiff.evaluation.projection import StrainProjection
from uniclothdiff.evaluation.stage import _pick, perceived_histories
from uniclothdiff.models.rollouts import LearnedDynamics, constant_velocity, no_motion
from uniclothdiff.registry import dynamics_models, perception_models
from uniclothdiff.train.saved import load_predictor


def repeated_last(history: np.ndarray) -> np.ndarray:
    """(B, H, V, 3) histories with every frame set to the last one: the same state, no velocity."""
    return np.repeat(history[:, -1:], history.shape[1], axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--garment", default=None, help="default: the params' first garment")
    ap.add_argument("--data", default="data", help="the folder holding assets/, simulate/ and fuse/")
    ap.add_argument("--models", default="models")
    args = ap.parse_args()
    params = load_params(args.params)
    ev, seed, g = params.evaluate, params.seed, args.garment or params.garments[0]
    data = Path(args.data)
    template = load_template(data / "assets" / f"{g}.npz")
    load = lambda ref: load_predictor(Path(args.models) / ref.folder, template)  # noqa: E731
    dpm = load(perception_models(g)["dpm"])
    dynamics = {role: load(ref) for role, ref in dynamics_models(g).items()}
    history = max(p.history for p in dynamics.values())
    episodes = _pick(list(read_episodes(data / "simulate" / g, split="test")), ev.max_items)
    cases, _ = make_cases(episodes, history, ev.horizon[g])
    estimated = perceived_histories(dpm, list(read_observations(data / "fuse" / g, split="test")), cases, seed,
                                    params.dpm.track_steps)
    truth = np.stack([c.episode.positions[:c.start + 1] for c in cases])
    variants = {"raw": estimated, "last estimate repeated": repeated_last(estimated),
                "true last state repeated": repeated_last(truth)}
    if ev.projection_sweeps:
        variants["projected"] = StrainProjection(template, params.simulate.max_stretch, ev.projection_sweeps)(estimated)
    grasp, actions = case_arrays(cases)
    models = list(dynamics)
    print(f"{g}: {len(cases)} held-out episodes, {cases[0].horizon} actions from frame {cases[0].start}")
    print("| history | history MSE mm² | edges outside % | " + " | ".join(models) + " | no motion | no motion / DDM |")
    print("|---" * (len(models) + 5) + "|")
    for label, hist in variants.items():  # fresh models per variant: each sees the evaluate stage's seeds
        rollouts = {name: LearnedDynamics(p, ev.samples, params.ddm.commit, seed)(hist, grasp, actions)
                    for name, p in dynamics.items()}
        rollouts["no_motion"] = no_motion(hist, grasp, actions)
        rollouts["constant_velocity"] = constant_velocity(hist, grasp, actions)
        table, _ = dynamics_table(rollouts, cases, ev.emd_points, seed, reference="ddm", name="dynamics_perceived")
        mse = {name: table["methods"][name]["mse_mm2"]["mean"] for name in (*models, "no_motion")}
        r = table["ratios"]["no_motion_over_ddm"]
        outside = plausibility(hist, template)["edges_outside_pct"]["mean"]
        print(f"| {label} | {np.mean(np.sum((hist - truth) ** 2, -1)) * 1e6:.0f} | {outside:.1f} | "
              + " | ".join(f"{mse[n]:.0f}" for n in (*models, "no_motion"))
              + f" | {r['ratio']:.3f} [{r['ci95_lo']:.3f}, {r['ci95_hi']:.3f}] |")


if __name__ == "__main__":
    main()
