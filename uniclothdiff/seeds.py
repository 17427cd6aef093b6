"""Every random stream of the project, derived from the study's `seed` (params.yaml) in one place.

Each stream is a pure function of the seed and the item it draws for, so a worker computes the same
bytes wherever, whenever and in whatever order it runs. The numbers below are part of the data:
changing a code or a rule changes every item of that stream (simulate's episodes, fuse's clouds, ...).

stream      used by                 derivation
simulation  sim/episodes.py         SeedSequence([seed, crc32(garment), kind (1 episode, 2 perception),
                                    index, attempt])
perception  perception/stage.py     SeedSequence([seed, crc32(garment), 3, source (1 perception state,
                                    2 episode frame), index, frame + 1, attempt])
planning    planning/trials.py      SeedSequence([seed, crc32(garment), 4, crc32(task), trial index,
                                    0 initial state | 1 loop])
capture     perception/ingest.py    SeedSequence([seed, capture index])
init        fitting.py              derive_seed("init", seed, kind, garment, variant): a model's initial
                                    weights (models/saved.make_net seeds torch with it)
training    training.py             derive_seed("order", seed, epoch), ("torch", seed, step, rank),
                                    ("noise", seed, step, rank x accumulation + micro-batch)
rollout     rollouts.py             seed + n: a LearnedDynamics' n-th call (evaluate, plan, serving)
bootstrap   evaluation/, planning/  SeedSequence([seed, 5, crc32(statistic)]): the paired bootstrap of one
                                    ratio or difference (e.g. "dynamics_gt/gnn_over_ddm"), so that adding a
                                    method changes no other interval
serving     serve/engine.py         int(SeedSequence([seed, crc32(garment), stream, index]).generate_state(1)[0]);
                                    stream: resample 0, dpm 1, dpm_spread 2, planner 3, ddm 4, ddm_spread 5

The study seed itself (no derivation) seeds the template patches (assets/patches.py) and, in evaluate, the
torch generator of the perception estimates and the numpy generator of the EMD subsets (metrics.py,
evaluation/); a closed-loop trial's DPM estimate uses its loop stream's draw. A train stage validates
with a fixed generator (0), so that its metric compares runs. `seed` is params.yaml's `seed` (a
request's seed for serving).
"""
from __future__ import annotations

import hashlib
import zlib

import numpy as np

SIMULATION = {"episode": 1, "perception": 2}  # sim items, by kind
PERCEPTION = 3  # fuse items; by the state's source:
PERCEPTION_SOURCE = {"perception": 1, "episode": 2, "manipulation": 3}
PLANNING = 4
BOOTSTRAP = 5
SERVING = {"resample": 0, "dpm": 1, "dpm_spread": 2, "planner": 3, "ddm": 4, "ddm_spread": 5}


def _garment(garment: str) -> int:
    return zlib.crc32(garment.encode())


def derive_seed(*parts: int | str) -> int:
    """A 63-bit seed that is a pure function of parts (stable across processes and runs)."""
    digest = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


def simulation(seed: int, garment: str, kind: str, index: int, attempt: int) -> np.random.SeedSequence:
    """One simulated item (kind: episode | perception) and attempt."""
    return np.random.SeedSequence([seed, _garment(garment), SIMULATION[kind], index, attempt])


def perception(seed: int, garment: str, source: str, index: int, frame: int, attempt: int) -> np.random.SeedSequence:
    """One fused observation of a state (source: perception | episode | manipulation; frame -1 for a perception
    state)."""
    return np.random.SeedSequence([seed, _garment(garment), PERCEPTION, PERCEPTION_SOURCE[source], index, frame + 1,
                                   attempt])


def planning(seed: int, garment: str, task: str, index: int, stream: int) -> np.random.SeedSequence:
    """One planning trial: stream 0 draws the initial state (shared by every variant of it), 1 the loop."""
    return np.random.SeedSequence([seed, _garment(garment), PLANNING, zlib.crc32(task.encode()), index, stream])


def capture(seed: int, index: int) -> np.random.SeedSequence:
    """The resampling of the index-th ingested capture."""
    return np.random.SeedSequence([seed, index])


def init(seed: int, kind: str, garment: str, variant: str | None) -> int:
    """The torch seed of a model's initial weights: each model of the study starts from its own draw."""
    return derive_seed("init", seed, kind, garment, variant)


def rollout(seed: int, call: int) -> int:
    """The torch generator seed of a dynamics model's call-th rollout."""
    return seed + call


def bootstrap(seed: int, statistic: str) -> np.random.SeedSequence:
    """The resampling of one paired statistic, named by its table and key."""
    return np.random.SeedSequence([seed, BOOTSTRAP, zlib.crc32(statistic.encode())])


def serving(seed: int, garment: str, stream: str, index: int = 0) -> int:
    """A request's seed for one of its draws (stream: a key of SERVING)."""
    return int(np.random.SeedSequence([seed, _garment(garment), SERVING[stream], index]).generate_state(1)[0])
