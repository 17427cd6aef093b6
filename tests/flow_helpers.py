"""Top-level functions for tests/test_flows.py (importable by worker processes)."""

from __future__ import annotations

import os
from pathlib import Path


def square(x):
    return x * x


def describe(x):
    """A deterministic, non-trivial result per item."""
    return {"item": x, "square": x * x, "text": f"item-{x}"}


def fail_once(arg):
    """arg = (marker_dir, x): raise for x == 2 unless the marker file already exists."""
    marker_dir, x = arg
    marker = Path(marker_dir) / f"failed-{x}"
    if x == 2 and not marker.exists():
        marker.write_text("failed once")
        raise RuntimeError(f"transient failure for {x}")
    return x * 10


def always_fail_on_three(x):
    if x == 3:
        raise ValueError(f"bad item {x}")
    return x


def crash_once(arg):
    """arg = (marker_dir, x): hard-kill the worker process once for x == 1."""
    marker_dir, x = arg
    marker = Path(marker_dir) / f"crashed-{x}"
    if x == 1 and not marker.exists():
        marker.write_text("crashed once")
        os._exit(13)
    return x + 100


def flaky(arg):
    """arg = (marker_dir, x): x == 1 crashes its worker once, x == 2 raises once; returns 10 * x."""
    marker_dir, x = arg
    if x == 1:
        crash_once(arg)
    return fail_once(arg)
