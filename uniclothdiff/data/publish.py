"""Publishing a stage's output folder whole: written as <out>.partial beside it, renamed over <out> at the end.

Readers (and DVC) only ever see a complete folder: a failed run leaves the previous output as it was,
and a killed one leaves at most a stale `.partial`, which the next run removes before it starts.
"""
from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .npz import write_json


def partial_folder(out: str | Path) -> Path:
    """The folder out is written into before it is published: <out>.partial, beside it."""
    out = Path(out)
    return out.with_name(out.name + ".partial")


@contextmanager
def publishing(out: str | Path, manifest: dict | None = None) -> Iterator[Path]:
    """Yield a fresh, empty <out>.partial folder to write into; when the block ends, publish it as out.

    A stale <out>.partial is removed first (its parent folders are made as needed). When the block
    returns, `manifest` (the dict as the block left it: the caller fills it in while writing; None when
    the block writes its own) is written as manifest.json, the previous out is removed and the folder
    renamed into its place. When the block raises, the partial folder is removed and out is untouched.
    """
    out = Path(out)
    tmp = partial_folder(out)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        if manifest is not None:
            write_json(tmp / "manifest.json", manifest)
    except BaseException:  # KeyboardInterrupt too: a stopped run leaves no half-written folder behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # The rename is atomic, but onto a non-empty folder it fails: the old output goes first.
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)
