"""The fuse example figure: camera frusta, the fused point cloud and the ground-truth mesh."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.observations import read_observations
from .cameras import Intrinsics


def frustum_lines(intrinsics: Intrinsics, world_from_camera: np.ndarray, depth_m: float = 0.15) -> list:
    """Line segments (pairs of world points) drawing a camera's viewing pyramid."""
    w, h = intrinsics.width, intrinsics.height
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64)
    rays = np.c_[(corners[:, 0] - intrinsics.cx) / intrinsics.fx, (corners[:, 1] - intrinsics.cy) / intrinsics.fy,
                 np.ones(4)] * depth_m
    R, t = world_from_camera[:3, :3], world_from_camera[:3, 3]
    far = rays @ R.T + t
    return [(t, p) for p in far] + [(far[k], far[(k + 1) % 4]) for k in range(4)]


def example_figure(fuse_dir: Path, template, out_png: Path, prefer: str = "combined") -> Path:
    """Draw one saved observation (preferring the given occlusion type) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = None
    for o in read_observations(fuse_dir):
        obs = obs or o
        if o.occlusion == prefer:
            obs = o
            break
    if obs is None:
        raise ValueError(f"{fuse_dir}: no observations to draw")
    intr = Intrinsics.from_array(obs.intrinsics)
    fig = plt.figure(figsize=(7, 6), dpi=110)
    ax = fig.add_subplot(projection="3d")
    v = obs.positions
    ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=np.asarray(template.faces), color="#9ecae1", alpha=0.35,
                    linewidth=0.1, edgecolor="#6baed6")
    p = obs.points
    ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=1.0, c="#d62728", depthshade=False, label=f"fused points ({len(p)})")
    for k, pose in enumerate(obs.cameras):
        for a, b in frustum_lines(intr, pose):
            ax.plot(*np.stack([a, b]).T, color="#333333", lw=0.8)
        ax.text(*pose[:3, 3], f"cam {k}", fontsize=7)
    allp = np.vstack([v, obs.cameras[:, :3, 3]])
    span = (allp.max(0) - allp.min(0)).max() / 2
    mid = (allp.max(0) + allp.min(0)) / 2
    ax.set(xlim=(mid[0] - span, mid[0] + span), ylim=(mid[1] - span, mid[1] + span), zlim=(0, 2 * span),
           xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_title(f"{obs.garment}: {len(obs.cameras)} cameras, occlusion '{obs.occlusion}', "
                 f"{obs.visible_fraction:.0%} of vertices visible", fontsize=9)
    ax.legend(loc="upper left", fontsize=8)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_png.with_name(out_png.name + ".tmp.png")
    fig.savefig(tmp, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out_png)
    return out_png
