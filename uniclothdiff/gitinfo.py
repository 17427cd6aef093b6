"""The git commit an artifact was built from, for the report's header and the deploy bundle's manifest."""
from __future__ import annotations

import subprocess
from pathlib import Path

CODE_PATHS = ("uniclothdiff", "stages", "dvc.yaml")  # what "uncommitted code changes" means


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def source_commit(root: Path | str = ".") -> dict:
    """{"commit": HEAD (None outside a git checkout), "dirty": whether tracked code differs (None if unknown)}."""
    commit = _git(Path(root), "rev-parse", "HEAD")
    status = _git(Path(root), "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS) if commit else None
    return {"commit": commit, "dirty": bool(status) if status is not None else None}
