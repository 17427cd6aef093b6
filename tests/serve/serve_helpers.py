"""Helpers of the deployment tests: a tiny study (untrained tiny DPM + DDM of a 64-vertex cloth, its
template, a fuse folder with two held-out observations) and the states requests are made of."""
from types import SimpleNamespace

import numpy as np
import torch
from helpers import tiny_params_dict

from uniclothdiff.assets import build_template, save_template
from uniclothdiff.config import SquareSpec, parse_params
from uniclothdiff.data.datasets import DynamicsStats, PerceptionStats
from uniclothdiff.data.npz import write_json, write_npz
from uniclothdiff.data.observations import pack_observations
from uniclothdiff.train.saved import make_net, model_config, save_model

MAX_POINTS = 4096
MAX_BODY = 1 << 20


def tiny_deploy_params_dict() -> dict:
    """The tiny study's params for one garment, with small request limits."""
    d = tiny_params_dict()
    d["garments"] = ["cloth"]
    d["deploy"] = {**d["deploy"], "max_points": MAX_POINTS, "max_body_bytes": MAX_BODY, "min_points": 32}
    return d


def tiny_params():
    return parse_params(tiny_deploy_params_dict())


def cloth_state(template, rng, lift=0.0):
    """The rest template on the table with a small random wrinkle (and the first row lifted by `lift`)."""
    v = np.asarray(template.vertices, dtype=np.float64).copy()
    v[:, 2] = 0.003 + 0.002 * rng.random(len(v))
    v[: int(np.sqrt(len(v))), 2] += lift
    return v


def cloud_of(vertices, rng, n=512):
    """A dense noisy cloud over a mesh's vertices (what a segmented capture looks like to the DPM)."""
    idx = rng.integers(0, len(vertices), n)
    return (vertices[idx] + rng.normal(0, 0.004, (n, 3)) * [1, 1, 0.2]).astype(np.float32)


def _save(kind, params, template, stats, out, variant="diffusion", hand=0.0):
    config = model_config(params, kind, "cloth", variant, template, hand)
    net = make_net(kind, config["net"], template, stats, init_seed=0)
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():  # small non-zero weights everywhere: outputs depend on every input
        for p in net.parameters():
            p.add_(0.02 * torch.randn(p.shape, generator=g))
    save_model(out, net, config, stats)


def write_fuse(folder, template, states, rng):
    folder.mkdir(parents=True)
    rows = [{"points": cloud_of(s, rng, 256), "positions": s.astype(np.float32), "occlusion": "self",
             "intrinsics": np.full(6, np.nan), "cameras": np.zeros((1, 4, 4)), "cameras_perturbed": np.zeros((1, 4, 4)),
             "visible_fraction": 1.0, "source": "perception", "index": k, "frame": -1, "split": "test", "seed": 0}
            for k, s in enumerate(states)]
    sha = write_npz(folder / "observations-0000.npz", pack_observations(rows))
    write_json(folder / "manifest.json", {"garment": "cloth", "observation_shards": ["observations-0000.npz"],
                                          "sha256": {"observations-0000.npz": sha}})


def make_study(root):
    """The tiny study under root (SimpleNamespace: params, template, folders, states and clouds)."""
    params = tiny_params()
    template = build_template("cloth", SquareSpec(kind="square", resolution=8, side_m=0.2), 6, 1e3, 1e-3, 0)
    (root / "assets").mkdir()
    save_template(template, root / "assets" / "cloth.npz")
    _save("dpm", params, template, PerceptionStats(0.05), root / "models" / "dpm" / "cloth-diffusion")
    ddm_stats = DynamicsStats(np.zeros(3), np.full(3, 0.005), np.full(3, 0.02), 0.05)
    _save("ddm", params, template, ddm_stats, root / "models" / "ddm" / "cloth-diffusion")
    rng = np.random.default_rng(0)
    write_fuse(root / "fuse" / "cloth", template, [cloth_state(template, rng), cloth_state(template, rng, 0.05)], rng)
    rng = np.random.default_rng(1)
    now, goal = cloth_state(template, rng), cloth_state(template, rng, 0.08)
    return SimpleNamespace(root=root, params=params, template=template, models=root / "models",
                           assets=root / "assets", fuse=root / "fuse", now=now, goal=goal,
                           cloud=cloud_of(now, rng), goal_cloud=cloud_of(goal, rng))
