"""What every params section shares: the pydantic base (unknown keys refused, values frozen), the
one-line error of a params file, and the range checks several sections use.

Each subpackage holds its own sections in its `config.py` (sim/config.py: `simulate`, ...);
`uniclothdiff/config.py` assembles them into the schema of params.yaml.
"""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class ConfigError(ValueError):
    """A params file that does not match the schema (message is one line)."""


class Section(BaseModel):
    """A params section: unknown keys are refused, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def check_range(value, lo_min: float, hi_max: float, name: str):
    """A (low, high) pair with lo_min <= low <= high <= hi_max, or a ValueError naming it."""
    lo, hi = value
    if not lo_min <= lo <= hi <= hi_max:
        raise ValueError(f"{name} = {list(value)} must satisfy {lo_min} <= low <= high <= {hi_max}")
    return value


def check_box(lo, hi, lo_name: str, hi_name: str) -> None:
    """An axis-aligned box: lo below hi on every axis, or a ValueError naming both."""
    if any(a >= b for a, b in zip(lo, hi)):
        raise ValueError(f"{lo_name} = {list(lo)} must be below {hi_name} = {list(hi)} on every axis")
