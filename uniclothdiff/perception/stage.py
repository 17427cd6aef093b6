"""The fuse stage: render every perception state (and the first frames of every episode: the perceived
histories of the dynamics models' training, validation and test) with randomised virtual depth cameras,
fuse and augment, write observation shards."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import flows, seeds
from ..data.episodes import read_episodes, read_perception_states
from ..data.npz import sha256_file, write_npz
from ..data.observations import pack_observations
from ..data.publish import publishing
from .cameras import perturb_extrinsics, preset, sample_camera_poses
from .fusion import augment_points, fuse_views
from .occluders import arm_occluder
from .raycast import SceneGeometry
from .sensor import SensorModel

_ATTEMPTS = 5


@dataclass(frozen=True)
class State:
    """A cloth state to observe, with where it came from."""

    positions: np.ndarray
    rigid: np.ndarray
    source: str
    index: int
    frame: int
    split: str


@dataclass(frozen=True)
class FuseJob:
    faces: np.ndarray
    fuse: object
    seed: int
    garment: str
    states: tuple


def sensor_model(fp) -> SensorModel:
    """The sensor model of the fuse params."""
    return SensorModel(noise_base_m=fp.noise_base_m, noise_quad_per_m=fp.noise_quad_per_m,
                       edge_threshold_m=fp.edge_threshold_m, edge_dropout=fp.edge_dropout,
                       grazing_deg=fp.grazing_deg, quantisation_m=fp.quantisation_m)


def observe(rng, positions, faces, rigid, fp, occlusion: str) -> dict:
    """One fused observation of a cloth state: cameras, occluders, rendering, sensor model, fusion."""
    intrinsics = preset(fp.camera, fp.image_scale)
    centre = positions.mean(axis=0)
    poses = sample_camera_poses(rng, fp.cameras, centre, fp.distance_m, fp.elevation_deg, fp.azimuth_deg)
    occluded = [] if occlusion == "self" else (
        [int(rng.integers(fp.cameras))] if occlusion == "external" else list(range(fp.cameras)))
    table_half = tuple(rigid[0, 8:10])  # the table is the first rigid row
    occluders = [arm_occluder(rng, poses[c][:3, 3], centre, table_half) for c in occluded]
    scene = SceneGeometry(positions, faces, rigid, np.concatenate(occluders) if occluders else np.zeros((0, 11)))
    sensor = sensor_model(fp)
    depths, masks = [], []
    for pose in poses:
        frame = scene.render(intrinsics, pose, cloth_window=True)
        depths.append(sensor.apply(rng, frame))
        masks.append(frame.is_cloth)
    perturbed = np.stack([perturb_extrinsics(rng, p, fp.calibration_rotation_deg, fp.calibration_translation_m)
                          for p in poses])
    fused = fuse_views(rng, depths, masks, intrinsics, perturbed)
    points, info = augment_points(rng, fused, fp.dropout, fp.jitter_m, fp.voxel_m, fp.points)
    visible = scene.visible_vertices(list(poses), intrinsics)
    return {"points": points, "positions": positions.astype(np.float32), "occlusion": occlusion,
            "intrinsics": intrinsics.as_array(), "cameras": np.asarray(poses), "cameras_perturbed": perturbed,
            "visible_fraction": float(visible.mean()), "dropout": float(info["dropout"]),
            "n_unique": int(info["n_unique"])}


def _item_rng(seed, garment, state: State, attempt: int):
    return np.random.default_rng(seeds.perception(seed, garment, state.source, state.index, state.frame, attempt))


def run_fuse_job(job: FuseJob) -> list:
    """Observe every state of a job (the unit of fan-out); a state with no visible cloth is redrawn."""
    fp = job.fuse
    kinds = list(fp.occlusion.weights())
    w = np.array([fp.occlusion.weights()[k] for k in kinds])
    out = []
    for st in job.states:
        row, reasons = None, []
        for attempt in range(_ATTEMPTS):
            rng = _item_rng(job.seed, job.garment, st, attempt)
            occlusion = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
            try:
                row = observe(rng, st.positions.astype(np.float64), job.faces, st.rigid, fp, occlusion)
            except ValueError as err:  # nothing of the cloth visible from these cameras
                reasons.append({"source": st.source, "index": st.index, "frame": st.frame, "attempt": attempt,
                                "reason": str(err)})
                continue
            row.update(source=st.source, index=st.index, frame=st.frame, split=st.split,
                       seed=int(rng.bit_generator.seed_seq.generate_state(1)[0]))
            break
        out.append((row, reasons))
    return out


def manipulation_frames(n_frames: int, first_frames: int, count: int) -> list[int]:
    """`count` frames of an episode of n_frames frames, evenly spread after its first frames and ending at its
    last: frame first + round(k (n - 1 - first) / count) for k = 1..count (distinct; fewer if it is short)."""
    span = n_frames - 1 - first_frames
    if count < 1 or span < 1:
        return []
    return sorted({first_frames + round(k * span / count) for k in range(1, count + 1)})


def states_to_observe(sim_dir: Path, episodes: list, first_frames: int, manipulation: int = 0) -> list[State]:
    """Every perception state, then the first frames of every dynamics episode (each with its split), then
    `manipulation` frames inside each training episode (source "manipulation": states in mid-manipulation
    for the DPM; none of the first frames, whose estimates make the dynamics models' perceived histories,
    and none of a held-out episode)."""
    states = [State(s.positions, s.rigid_geometry, "perception", s.index, -1, s.split)
              for s in read_perception_states(sim_dir)]
    for ep in episodes:
        for f in range(min(first_frames, len(ep.positions))):
            states.append(State(ep.positions[f], ep.rigid_geometry[f], "episode", ep.index, f, ep.split))
    for ep in episodes:
        if ep.split == "train":
            for f in manipulation_frames(len(ep.positions), first_frames, manipulation):
                states.append(State(ep.positions[f], ep.rigid_geometry[f], "manipulation", ep.index, f, ep.split))
    return states


def fuse_garment(params, garment: str, template, sim_dir: Path, out_dir: Path) -> dict:
    """Fuse one garment's simulated states into observation shards in out_dir; returns the manifest."""
    fp, compute = params.fuse, params.compute
    t0 = time.time()
    episodes = list(read_episodes(sim_dir))
    states = states_to_observe(sim_dir, episodes, fp.dynamics_first_frames, fp.manipulation_frames_of(garment))
    per = fp.observations_per_shard
    jobs = [FuseJob(np.asarray(template.faces), fp, params.seed, garment,
                    tuple(states[a:a + per])) for a in range(0, len(states), per)]
    results = flows.map_items(run_fuse_job, jobs, workers=compute.workers, dask_address=compute.dask_address,
                              retries=compute.retries, desc=f"fuse {garment}")
    manifest = {"garment": garment, "seed": params.seed, "observation_shards": [], "sha256": {}, "rejected": [],
                "failed": [], "simulate_manifest_sha256": sha256_file(sim_dir / "manifest.json"),
                # Every training episode, fused or not: the perception models split mid-manipulation frames
                # by the dynamics models' episode split, which a dropped observation must not shift.
                "train_episodes": sorted(e.index for e in episodes if e.split == "train")}
    with publishing(out_dir, manifest) as tmp:
        counts = {"observations": 0, "perception": 0, "episode": 0, "manipulation": 0, "self": 0, "external": 0,
                  "combined": 0}
        visible, dropout = [], []
        for job, items in zip(jobs, results):
            rows = [r for r, _ in items if r is not None]
            manifest["rejected"] += [x for _, reasons in items for x in reasons]
            manifest["failed"] += [{"source": st.source, "index": st.index, "frame": st.frame}
                                   for st, (r, _) in zip(job.states, items) if r is None]
            if not rows:
                continue
            name = f"observations-{len(manifest['observation_shards']):04d}.npz"
            manifest["sha256"][name] = write_npz(tmp / name, pack_observations(rows))
            manifest["observation_shards"].append(name)
            for r in rows:
                counts["observations"] += 1
                counts[r["source"]] += 1
                counts[r["occlusion"]] += 1
                visible.append(r["visible_fraction"])
                dropout.append(r["dropout"])
        manifest["counts"] = counts
        manifest["points_per_observation"] = fp.points
        manifest["mean_visible_fraction"] = float(np.mean(visible)) if visible else None
        manifest["dropout_range_seen"] = [float(np.min(dropout)), float(np.max(dropout))] if dropout else None
    manifest["wall_s"] = time.time() - t0
    return manifest


def summary(garment: str, m: dict) -> str:
    """The fuse stage's one-line report of a manifest."""
    c = m["counts"]
    return (f"fuse {garment}: {c['observations']} observations ({c['perception']} perception states, {c['episode']} "
            f"episode frames, {c.get('manipulation', 0)} mid-manipulation frames; self {c['self']}, external {c['external']}, combined {c['combined']}), mean visible "
            f"fraction {m['mean_visible_fraction']:.2f}, {len(m['failed'])} given up, {m['wall_s']:.1f} s")
