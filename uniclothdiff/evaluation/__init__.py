"""Held-out evaluation: perception and long-horizon dynamics tables, with every baseline."""
from .dynamics import Case, case_arrays, dynamics_table, make_cases
from .perception import estimate, perception_table
from .scoring import METRICS, row, score, score_many, uncertainty
from .stage import evaluate_garment

__all__ = ["Case", "case_arrays", "dynamics_table", "make_cases", "estimate", "perception_table",
           "METRICS", "row", "score", "score_many", "uncertainty", "evaluate_garment"]
