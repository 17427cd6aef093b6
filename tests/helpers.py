"""Plain helpers shared by the tests (importable as `helpers`: tests/ is on pytest's pythonpath)."""
import os
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _plain_prior():
    from uniclothdiff.data.datasets import DynamicsPrior

    return DynamicsPrior(velocity=True, vertex_action=True, height=True, pin_grasp=True, residual_velocity=False)


# The dynamics prior of the tests' hand-built models unless they say otherwise (no residual velocity).
PLAIN_PRIOR = _plain_prior()


def tool_env(**extra: str) -> dict:
    """This process's environment with this venv's dvc and python first on PATH, plus extra variables."""
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", **extra)


def run_status(cmd, cwd, **extra: str) -> subprocess.CompletedProcess:
    """Run a command under tool_env(**extra), whatever its exit status; its text output captured."""
    # The timeout is far above any expected run: a loaded machine is slow, not wrong.
    return subprocess.run(cmd, cwd=cwd, env=tool_env(**extra), capture_output=True, text=True, timeout=1800)


def run(cmd, cwd) -> str:
    """Run a command (this venv's dvc and python first on PATH); its stdout + stderr; fails on non-zero exit."""
    r = run_status(cmd, cwd)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout + r.stderr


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
    d["fuse"].update(points=256, image_scale=0.25, dynamics_first_frames=2, manipulation_frames=1)
    shared = dict(warmup_steps=1, checkpoint_every=2, log_every=1, val_fraction=0.0)
    d["training"].update(shared)
    for kind in ("dpm", "ddm", "gnn", "template_fit"):
        d[kind].update(steps=4, batch_size=2, **shared)
    for kind in ("dpm", "ddm"):
        d[kind]["net"] = {"preset": "tiny", "overrides": {}}
        d[kind]["diffusion"].update(steps=10, sample_steps=2)
    d["dpm"]["diffusion"]["sample_steps"] = 3
    d["dpm"]["track_steps"] = 2  # of the DPM's 3 sampler steps: the tiny study's histories and trials are tracked
    d["ddm"].update(history=2, future=2, commit=2)
    d["gnn"].update(particles=16, hidden=16, message_steps=2, history=2)
    d["template_fit"].update(hidden=16, layers=2, groups=8, group_size=8)
    d["evaluate"].update(emd_points=64)
    d["plan"].update(tasks={"cloth": ["pull"], "tshirt": ["pull"]}, occlusions=["self"], trials=1,
                     fold_task={"cloth": "pull", "tshirt": "pull"}, variant_trials=1, iterations=1, samples=2,
                     elites=1, horizon=2, sample_steps=1, uncertainty_samples=2, emd_points=32)
    return d


def overfit_losses(loss_fn, parameters, steps: int, lr: float = 1e-3) -> list[float]:
    """Adam on one fixed batch: the loss after each of `steps` updates (loss_fn takes no argument)."""
    import torch

    opt = torch.optim.Adam(list(parameters), lr=lr)
    losses = []
    for _ in range(steps):
        loss = loss_fn()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses


class LookupPerception:
    """A perception 'model' whose estimate of a cloud is a given mesh: lookup maps a cloud's bytes to it."""

    variant, stochastic = "regression", False

    def __init__(self, lookup):
        self.lookup = lookup

    def predict(self, points, samples=1, generator=None):
        import numpy as np
        import torch

        return torch.from_numpy(np.stack([self.lookup[p.numpy().tobytes()] for p in points]))[None]


def perception_observation(index: int, positions, rng):
    """A held-out perception Observation of the mesh positions (V, 3): 64 of its vertices, 1 mm of noise."""
    import numpy as np

    from uniclothdiff.data.observations import Observation

    pos = np.asarray(positions, np.float32)
    pts = (pos[rng.integers(0, len(pos), 64)] + rng.normal(0, 1e-3, (64, 3))).astype(np.float32)
    return Observation(pts, pos, "self", np.full(6, np.nan), np.eye(4)[None], np.eye(4)[None], 1.0, "cloth",
                       "perception", index, -1, "test", 0)
