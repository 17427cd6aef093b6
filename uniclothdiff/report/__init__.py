"""The report stage: the paper's tables and figures regenerated from this run's outputs."""
from .stage import build_figures, build_report, render_tables

__all__ = ["build_figures", "build_report", "render_tables"]
