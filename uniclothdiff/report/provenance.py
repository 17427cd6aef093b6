"""The report's header: which code, which params, how much data, how long each stage took."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ..gitinfo import source_commit


def code_commit(root: Path) -> str:
    """The git commit of the code the report was built from ("unknown" outside a git checkout)."""
    c = source_commit(root)
    if c["commit"] is None:
        return "unknown (not a git checkout)"
    return f"{c['commit'][:12]} (with uncommitted code changes)" if c["dirty"] else c["commit"][:12]


def params_hash(params) -> str:
    """sha256 (first 12 hex digits) of the validated params, independent of YAML layout and comments.

    `compute` (workers, Dask address) is left out: results do not depend on it.
    """
    blob = json.dumps(params.model_dump(mode="json", exclude={"compute"}), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def folder_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def data_rows(results: dict, data: Path) -> list[list[str]]:
    """One row per garment: template size, dynamics and perception data, training items."""
    rows = []
    for g, r in results.items():
        sc, fc = r.simulate_manifest["counts"], r.fuse_manifest["counts"]
        dpm = r.training.get(f"train_dpm-{g}-diffusion", {})
        ddm = r.training.get(f"train_ddm-{g}-diffusion", {})
        rows.append([g, str(r.template.n_vertices), f"{sc['episodes']} ({sc['test_episodes']} held out)",
                     str(sc["transitions"]), str(sc["perception_states"]), str(fc["observations"]),
                     f"{dpm.get('train_items', '?')} / {ddm.get('train_items', '?')}",
                     " + ".join(_mb(folder_bytes(Path(data) / stage / g)) for stage in ("simulate", "fuse"))])
    return rows


DATA_HEADER = ["garment", "vertices", "episodes", "transitions", "perception states", "fused observations",
               "train items DPM / DDM", "simulate + fuse on disk"]


def time_rows(timings: dict[str, dict]) -> list[list[str]]:
    """One row per recorded stage run, then the total."""
    rows = [[name.replace("-", "@", 1), f"{t['wall_s'] / 60:.1f}"] for name, t in timings.items()]
    if timings:
        rows.append(["**total**", f"**{sum(t['wall_s'] for t in timings.values()) / 60:.1f}**"])
    return rows
