"""The report's header: which code, which params, how much data.

Provenance is content, not git state: the header names the hash of the package source (the fingerprint
the training checkpoints carry) and of the params, so the same inputs and code give the same header on
any machine and commit. The commit that holds a code hash is the one whose committed report names it
(`commits_with_code`, the `uniclothdiff provenance` verb).
"""
from __future__ import annotations

import hashlib
import json
import re
import subprocess
from pathlib import Path

from ..registry import ModelRef

REPORT = "reports/tables.md"
DIGITS = 12  # hex digits of a hash in the header
_CODE_LINE = re.compile(r"^- \*\*Code:\*\* source hash `([0-9a-f]+)`", re.MULTILINE)


def code_hash() -> str:
    """sha256 (first 12 hex digits) of the package source: the training checkpoints' code fingerprint."""
    from ..train.checkpoint import code_fingerprint

    return code_fingerprint()[:DIGITS]


def code_line(digest: str) -> str:
    """The header's code line (commits_with_code reads it back)."""
    return (f"- **Code:** source hash `{digest[:DIGITS]}` (sha256 of the package's `.py` files; "
            f"`uniclothdiff provenance {digest[:DIGITS]}` names the commits holding this report)")


def _git(root: Path, *args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=60,
                              check=True).stdout
    except (OSError, subprocess.SubprocessError) as err:
        detail = (getattr(err, "stderr", None) or str(err)).strip().splitlines() or [type(err).__name__]
        raise ValueError(f"git {args[0]} in {root}: {detail[0]}") from None


def commits_with_code(digest: str, root: Path | str = ".", report: str = REPORT) -> list[tuple[str, str]]:
    """(commit, subject) of every commit, oldest first, that committed a report naming this code hash.

    digest: the header's 12 hex digits, a longer hash (a bundle's code_sha256) or a prefix of 7 or more.
    """
    want = digest.strip().lower()[:DIGITS]
    if not re.fullmatch(r"[0-9a-f]{7,}", want):
        raise ValueError(f"code hash {digest!r}: expected at least 7 hex digits")
    found = []
    for line in _git(Path(root), "log", "--reverse", "--format=%H %s", "--", report).splitlines():
        commit, _, subject = line.partition(" ")
        try:
            text = _git(Path(root), "show", f"{commit}:{report}")
        except ValueError:  # the commit deleted the report
            continue
        m = _CODE_LINE.search(text)
        if m and m.group(1).startswith(want):
            found.append((commit, subject))
    return found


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
        dpm = r.training.get(ModelRef("dpm", g, "diffusion"), {})
        ddm = r.training.get(ModelRef("ddm", g, "diffusion"), {})
        rows.append([g, str(r.template.n_vertices), f"{sc['episodes']} ({sc['test_episodes']} held out)",
                     str(sc["transitions"]), str(sc["perception_states"]), str(fc["observations"]),
                     f"{dpm.get('train_items', '?')} / {ddm.get('train_items', '?')}",
                     " + ".join(_mb(folder_bytes(Path(data) / stage / g)) for stage in ("simulate", "fuse"))])
    return rows


DATA_HEADER = ["garment", "vertices", "episodes", "transitions", "perception states", "fused observations",
               "train items DPM / DDM", "simulate + fuse on disk"]
