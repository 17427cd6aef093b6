"""The report's figures, in one style: matplotlib (Agg), PNG, written atomically.

Each builder takes plain arrays / DataFrames (what report/inputs.py reads) and a PNG path, so it can
be tested on synthetic inputs.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

COLORS = {"ddm": "#e6550d", "dpm": "#e6550d", "transformer": "#3182bd", "gnn": "#31a354",
          "template_fit": "#756bb1", "analytical": "#d62728", "no_motion": "#969696", "constant_velocity": "#636363",
          "ddm_mean": "#fdae6b", "dpm_mean": "#fdae6b", "truth": "#252525", "dpm_perceived_history": "#e6550d"}
LABELS = {"ddm": "DDM", "dpm": "DPM", "transformer": "Transformer", "gnn": "GNN", "template_fit": "Template fit",
          "analytical": "Analytical sim.", "no_motion": "No motion", "constant_velocity": "Constant velocity",
          "ddm_mean": "DDM (sample mean)", "dpm_mean": "DPM (sample mean)", "truth": "Ground truth",
          "dpm_perceived_history": "DPM, perceived histories"}
PROJECTED = "_projected"  # a perception method's estimate after the strain projection (evaluation/projection.py)
for _m in ("dpm", "transformer", "template_fit"):
    COLORS[_m + PROJECTED], LABELS[_m + PROJECTED] = COLORS[_m], f"{LABELS[_m]}, projected"
REFERENCES = ("no_motion", "constant_velocity")  # dashed in the curves, left out of the example figures
STYLE = {"figure.dpi": 110, "savefig.dpi": 110, "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9,
         "legend.fontsize": 8, "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False,
         "axes.spines.right": False}
ERROR_CMAP = "viridis"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextlib.contextmanager
def figure(path: Path, *args, **kwargs):
    """A styled figure saved atomically to path on exit (nothing is left behind on an error)."""
    plt = _plt()
    path = Path(path)
    with plt.rc_context(STYLE):
        fig = plt.figure(*args, **kwargs)
        try:
            yield fig
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(path.name + ".tmp.png")
            fig.savefig(tmp, bbox_inches="tight")
            os.replace(tmp, path)
        finally:
            plt.close(fig)


def _methods(df, metric: str) -> list[str]:
    suffix = f"_{metric}"
    return [c[:-len(suffix)] for c in df.columns if c.endswith(suffix)]


def dynamics_curves(curves: dict, path: Path, metric: str = "mse_mm2") -> Path:
    """Long-horizon error per step with 95% CI bands (the paper's Fig. 4).

    curves: {(garment, input label): DataFrame with step, <method>_<metric>, <method>_<metric>_ci95}.
    """
    garments = list(dict.fromkeys(g for g, _ in curves))
    inputs = list(dict.fromkeys(i for _, i in curves))
    with figure(path, figsize=(4.2 * len(garments), 3.2 * len(inputs) + 0.4), layout="constrained") as fig:
        axes = np.atleast_2d(fig.subplots(len(inputs), len(garments), squeeze=False))
        for (g, inp), df in curves.items():
            ax = axes[inputs.index(inp), garments.index(g)]
            for m in _methods(df, metric):
                y = df[f"{m}_{metric}"].to_numpy(float)
                ci = df.get(f"{m}_{metric}_ci95")
                style = {"ls": "--"} if m in REFERENCES else {}
                ax.plot(df["step"], y, marker="o", ms=3, color=COLORS.get(m), label=LABELS.get(m, m), **style)
                if ci is not None:
                    ci = np.nan_to_num(ci.to_numpy(float))
                    ax.fill_between(df["step"], y - ci, y + ci, color=COLORS.get(m), alpha=0.15, lw=0)
            ax.set(title=f"{g}: {inp} input", xlabel="prediction step", ylabel="vertex MSE (mm²)")
            ax.set_ylim(bottom=0)
        handles = {}
        for ax in axes.ravel():  # one legend for every method of every panel
            for h, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, h)
        fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncols=len(handles))
    return path


def _mesh_axes(ax, pts_all: np.ndarray):
    lo, hi = pts_all.min(0), pts_all.max(0)
    mid, span = (lo + hi) / 2, (hi - lo).max() / 2 + 1e-3
    ax.set(xlim=(mid[0] - span, mid[0] + span), ylim=(mid[1] - span, mid[1] + span),
           zlim=(max(0.0, mid[2] - span), max(0.0, mid[2] - span) + 2 * span))
    ax.view_init(elev=55, azim=-60)
    ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])


def _draw_mesh(ax, v: np.ndarray, faces: np.ndarray, values=None, vmax: float = 1.0, color="#9ecae1"):
    """A mesh as a light surface, with its vertices coloured by values (mm) when given."""
    ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=faces, color=color, alpha=0.25, linewidth=0.0)
    if values is None:
        return ax.scatter(*v.T, s=1.5, c=color, depthshade=False)
    return ax.scatter(*v.T, s=2.5, c=values, cmap=ERROR_CMAP, vmin=0, vmax=vmax, depthshade=False)


def _error_mm(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.linalg.norm(pred - truth, axis=-1) * 1e3


def qualitative_rollouts(examples: dict, key: str, faces: np.ndarray, path: Path, title: str) -> Path:
    """Predicted states coloured by each vertex's L2 error to the truth (the paper's Fig. 5).

    examples: the evaluate stage's examples.npz; key: dynamics_gt | dynamics_perceived.
    Rows: ground truth, then every method; columns: the recorded steps.
    """
    methods = [m for m in examples[f"{key}_methods"].tolist() if m not in REFERENCES and not m.endswith("_mean")]
    truth, steps = examples[f"{key}_truth"], examples[f"{key}_steps"]
    errors = {m: _error_mm(examples[f"{key}_{m}"], truth) for m in methods}
    vmax = float(np.percentile(np.concatenate([e.ravel() for e in errors.values()]), 98)) or 1.0
    pts = np.concatenate([truth.reshape(-1, 3)] + [examples[f"{key}_{m}"].reshape(-1, 3) for m in methods])
    rows = ["truth", *methods]
    with figure(path, figsize=(2.6 * len(steps) + 0.8, 2.4 * len(rows))) as fig:
        sc = None
        for i, row in enumerate(rows):
            for j, step in enumerate(steps):
                ax = fig.add_subplot(len(rows), len(steps), i * len(steps) + j + 1, projection="3d")
                if row == "truth":
                    _draw_mesh(ax, truth[j], faces, color=COLORS["truth"])
                    label = "ground truth"
                else:
                    e = errors[row][j]
                    sc = _draw_mesh(ax, examples[f"{key}_{row}"][j], faces, e, vmax, COLORS.get(row, "#9ecae1"))
                    label = f"{LABELS.get(row, row)}: {np.mean(e):.0f} mm mean"
                _mesh_axes(ax, pts)
                ax.set_title(f"step {step}\n{label}" if i == 0 else label, fontsize=8)
        if sc is not None:
            fig.colorbar(sc, ax=fig.axes, shrink=0.5, label="vertex L2 error (mm)")
        fig.suptitle(title)
    return path


def state_estimation(examples: dict, faces: np.ndarray, path: Path, title: str) -> Path:
    """Partial fused cloud, every method's estimate coloured by error, and the truth (the paper's Fig. 3)."""
    methods = examples["perception_methods"].tolist()
    pts, truth, occ = examples["perception_points"], examples["perception_truth"], examples["perception_occlusion"]
    errors = {m: _error_mm(examples[f"perception_{m}"], truth) for m in methods}
    vmax = float(np.percentile(np.concatenate([e.ravel() for e in errors.values()]), 98)) or 1.0
    cols = ["cloud", *methods, "truth"]
    with figure(path, figsize=(2.5 * len(cols) + 0.8, 2.5 * len(truth))) as fig:
        sc = None
        for i in range(len(truth)):
            everything = np.concatenate([pts[i], truth[i]] + [examples[f"perception_{m}"][i] for m in methods])
            for j, col in enumerate(cols):
                ax = fig.add_subplot(len(truth), len(cols), i * len(cols) + j + 1, projection="3d")
                if col == "cloud":
                    ax.scatter(*pts[i].T, s=0.8, c="#d62728", depthshade=False)
                    label = f"fused cloud ({occ[i]})"
                elif col == "truth":
                    _draw_mesh(ax, truth[i], faces, color=COLORS["truth"])
                    label = "ground truth"
                else:
                    e = errors[col][i]
                    sc = _draw_mesh(ax, examples[f"perception_{col}"][i], faces, e, vmax)
                    label = f"{LABELS.get(col, col)}: {np.mean(e):.0f} mm"
                _mesh_axes(ax, everything)
                ax.set_title(label, fontsize=8)
        if sc is not None:
            fig.colorbar(sc, ax=fig.axes, shrink=0.5, label="vertex L2 error (mm)")
        fig.suptitle(title)
    return path


def edge_ratio_distribution(histograms: dict, band: tuple[float, float], path: Path) -> Path:
    """Per garment (a column): every method's edge lengths over their rest lengths as a share of its edges per
    log-spaced bin (top) and as a cumulative share (bottom), log x, the plausible band shaded.

    histograms: {garment: DataFrame with ratio_lo, ratio_hi and each method's edge count per bin}
    (evaluate's edge_ratios.csv); band: the plausible range (lo, hi).
    """
    garments = list(histograms)
    with figure(path, figsize=(4.4 * len(garments), 6.0), layout="constrained") as fig:
        axes = fig.subplots(2, len(garments), squeeze=False, sharex=True)
        for j, g in enumerate(garments):
            df = histograms[g]
            lo, hi = df["ratio_lo"].to_numpy(float), df["ratio_hi"].to_numpy(float)
            edges = np.append(lo, hi[-1])
            for m in [c for c in df.columns if c not in ("ratio_lo", "ratio_hi")]:
                counts = df[m].to_numpy(float)
                share = counts / max(counts.sum(), 1.0)
                style = {"color": COLORS.get(m), "label": LABELS.get(m, m), "lw": 1.6 if m == "truth" else 1.2,
                         "ls": "--" if m == "dpm_perceived_history" else "-." if m.endswith(PROJECTED) else "-"}
                axes[0, j].stairs(share * 100.0, edges, **style)
                axes[1, j].plot(np.append(lo[0], hi), np.append(0.0, np.cumsum(share)) * 100.0, **style)
            for ax in axes[:, j]:
                ax.axvspan(*band, color="#31a354", alpha=0.12, lw=0)
                ax.axvline(1.0, color="k", lw=0.6, ls=":")
                ax.set_xscale("log")
                ax.set_xlim(edges[0], edges[-1])
            axes[0, j].set(title=f"{g}: edge length / rest length", ylabel="edges per bin (%)")
            axes[1, j].set(xlabel=f"edge length / rest length (band: plausible [{band[0]:g}, {band[1]:g}])",
                           ylabel="edges at or below (%)", ylim=(0, 100))
        handles = {}
        for ax in axes.ravel():
            for h, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, h)
        fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncols=min(len(handles), 5))
    return path


def planning_curves(emd_mean: dict, threshold: dict, success_mm: dict, path: Path,
                    variant_task: dict | None = None) -> Path:
    """Per garment: mean EMD to the goal after each action per system variant, and success vs threshold.

    emd_mean / threshold: {garment: DataFrame} (plan_emd_mean.csv / plan_threshold.csv);
    success_mm: {garment: the success threshold of the study}; variant_task: {garment: task of the variant trials}.
    """
    garments = list(emd_mean)
    with figure(path, figsize=(8.4, 3.0 * len(garments)), layout="constrained") as fig:
        axes = fig.subplots(len(garments), 2, squeeze=False)
        for i, g in enumerate(garments):
            ax = axes[i, 0]
            df = emd_mean[g]
            for col in [c for c in df.columns if c != "step"]:
                dyn, per = col.split("+")
                ax.plot(df["step"], df[col], marker="o", ms=2.5, color=COLORS.get(dyn),
                        ls="-" if per == "dpm" else ":", label=f"{LABELS.get(dyn, dyn)} + {LABELS.get(per, per)}")
            ax.axhline(success_mm[g], color="k", lw=0.8, ls="--", label="success threshold")
            task = (variant_task or {}).get(g, "variant")
            ax.set(title=f"{g}: EMD to the goal ({task} trials)", xlabel="executed actions", ylabel="EMD (mm)")
            ax.set_ylim(bottom=0)
            ax.legend(fontsize=7)
            ax = axes[i, 1]
            t = threshold[g]
            ax.plot(t["threshold_mm"], t["success_rate"], marker="o", color=COLORS["ddm"], label="DDM + DPM")
            ax.axvline(success_mm[g], color="k", lw=0.8, ls="--")
            ax.set(title=f"{g}: success against the EMD threshold", xlabel="EMD threshold (mm)",
                   ylabel="success rate", ylim=(-0.02, 1.02))
            ax.legend()
    return path


def planning_strip(record: dict, faces: np.ndarray, path: Path, title: str, max_frames: int = 6) -> Path:
    """One closed-loop trial as an image strip: true state (grey) over the goal (orange), grasp and action."""
    states, goal, grasp, actions = record["states"], record["goal"], record["grasp"], record["actions"]
    emd = record["emd_per_step_mm"]
    n = len(states) - 1  # the last entry is the state after release and settling
    picks = np.unique(np.linspace(0, n - 1, min(max_frames, n)).round().astype(int)) if n > 0 else np.array([0])
    frames = [*picks.tolist(), "final"]
    pts = np.concatenate([states.reshape(-1, 3), goal])
    with figure(path, figsize=(2.6 * len(frames), 2.9)) as fig:
        for j, f in enumerate(frames):
            ax = fig.add_subplot(1, len(frames), j + 1, projection="3d")
            ax.plot_trisurf(*goal.T, triangles=faces, color=COLORS["ddm"], alpha=0.18, linewidth=0.0)
            x = states[-1] if f == "final" else states[f]
            ax.plot_trisurf(*x.T, triangles=faces, color="#636363", alpha=0.55, linewidth=0.0)
            if f != "final" and f < len(grasp):
                p, a = x[grasp[f]], actions[f]
                ax.scatter(*p, s=25, c="#d62728", depthshade=False)
                ax.quiver(*p, *(a * 3), color="#d62728", lw=1.5)  # drawn 3x longer than the step
            _mesh_axes(ax, pts)
            label = (f"final (released): EMD {record['final_emd_mm']:.0f} mm" if f == "final"
                     else f"before action {f + 1}: EMD {emd[f]:.0f} mm" if f < len(grasp)
                     else f"after action {f}: EMD {emd[f]:.0f} mm")
            ax.set_title(label, fontsize=8)
        ok = "success" if bool(record["success"]) else "failure"
        fig.suptitle(f"{title}: {ok} (threshold {float(record['success_emd_mm']):.0f} mm); "
                     "grey = true state, orange = goal, red = grasp and next action (x3)")
    return path
