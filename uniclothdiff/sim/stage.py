"""The simulate stage: fan episodes and perception states out, write shards and a manifest."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import flows
from ..data.episodes import pack_episodes, pack_perception
from ..data.npz import sha256_file, write_npz
from ..data.publish import publishing
from .episodes import REJECTION_REASONS, simulate_item


@dataclass(frozen=True)
class ShardJob:
    """A shard's worth of items for one worker (everything it needs travels with it)."""

    template: object
    sim: object
    seed: int
    garment: str
    kind: str  # "episode" | "perception"
    indices: tuple[int, ...]


def run_shard(job: ShardJob) -> list:
    """Simulate every item of a shard (the unit of fan-out)."""
    return [simulate_item(job.template, job.sim, job.seed, job.garment, job.kind, i) for i in job.indices]


def _jobs(template, sim, seed, garment, kind, count):
    per = sim.episodes_per_shard
    return [ShardJob(template, sim, seed, garment, kind, tuple(range(a, min(a + per, count))))
            for a in range(0, count, per)]


def rejection_counts(rejected: list) -> dict:
    """How many rejected attempts each reason (REJECTION_REASONS) accounts for."""
    counts = {r: 0 for r in REJECTION_REASONS}
    for r in rejected:
        text = r["reason"].split(": ", 1)[-1]  # episodes prefix the step ("step 3: ...")
        key = next((k for k in REJECTION_REASONS if text.startswith(k)), "other")
        counts[key] = counts.get(key, 0) + 1
    return counts


def test_indices(n_episodes: int, test_fraction: float) -> set[int]:
    """Held-out items: the last ceil(fraction * n) indices."""
    n_test = int(np.ceil(test_fraction * n_episodes)) if test_fraction > 0 else 0
    return set(range(n_episodes - n_test, n_episodes))


def simulate_garment(params, garment: str, template, template_path: Path, out_dir: Path, progress=True) -> dict:
    """Simulate one garment's episodes and perception states into out_dir; returns the manifest."""
    sim, compute = params.simulate, params.compute
    t0 = time.time()
    jobs = _jobs(template, sim, params.seed, garment, "episode", sim.episodes) + \
        _jobs(template, sim, params.seed, garment, "perception", sim.perception_states)
    results = flows.map_items(run_shard, jobs, workers=compute.workers, dask_address=compute.dask_address,
                              retries=compute.retries, desc=f"simulate {garment}")
    held_out = test_indices(sim.episodes, sim.test_fraction)
    held_out_states = test_indices(sim.perception_states, sim.test_fraction)
    manifest = {"garment": garment, "seed": params.seed, "template_sha256": sha256_file(template_path),
                "seed_rule": "SeedSequence([seed, crc32(garment), kind (1 episode, 2 perception), index, attempt])",
                "n_vertices": template.n_vertices, "episode_shards": [], "perception_shards": [], "sha256": {},
                "rejected": [], "failed": [], "counts": {}}
    with publishing(out_dir, manifest) as tmp:
        n_ep = n_pc = steps = first_ok = time_steps = halved = 0
        for job, items in zip(jobs, results):
            first_ok += sum(1 for it in items if it.arrays is not None and it.attempt == 0)
            time_steps += sum(it.time_steps for it in items)
            halved += sum(it.steps_halved for it in items)
            manifest["rejected"] += [r for it in items for r in it.rejected]
            manifest["failed"] += [it.index for it in items if it.arrays is None]
            good = [it for it in items if it.arrays is not None]
            if not good:
                continue
            if job.kind == "episode":
                name = f"episodes-{len(manifest['episode_shards']):04d}.npz"
                arrays = pack_episodes(good, ["test" if it.index in held_out else "train" for it in good])
                manifest["episode_shards"].append(name)
                n_ep += len(good)
                steps += len(arrays["actions"])
            else:
                name = f"perception-{len(manifest['perception_shards']):04d}.npz"
                arrays = pack_perception(good, ["test" if it.index in held_out_states else "train" for it in good])
                manifest["perception_shards"].append(name)
                n_pc += len(good)
            manifest["sha256"][name] = write_npz(tmp / name, arrays)
        manifest["counts"] = {"episodes": n_ep, "perception_states": n_pc, "transitions": steps,
                              "test_episodes": len([i for i in held_out if i not in manifest["failed"]]),
                              "rejected_attempts": len(manifest["rejected"]),
                              "rejected_by_reason": rejection_counts(manifest["rejected"]),
                              "accepted_first_attempt": first_ok, "given_up": len(manifest["failed"]),
                              "time_steps": time_steps, "time_steps_halved": halved}
        manifest["shapes"] = {"positions": ["T+1", template.n_vertices, 3], "actions": ["T", 3], "grasp": ["T"]}
    manifest["wall_s"] = time.time() - t0
    return manifest


def summary(garment: str, m: dict) -> str:
    """The simulate stage's one-line report of a manifest."""
    c = m["counts"]
    return (f"simulate {garment}: {c['episodes']} episodes ({c['transitions']} transitions, {c['test_episodes']} held "
            f"out), {c['perception_states']} perception states, {c['rejected_attempts']} rejected attempts, "
            f"{len(m['failed'])} given up, {c['time_steps_halved']} of {c['time_steps']} time steps halved, "
            f"{m['wall_s']:.1f} s")
