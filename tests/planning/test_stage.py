"""The plan stage's tables on hand-made trials: paired final-EMD differences, stop counts, walked-away trials."""
import numpy as np
import pytest

from helpers import tiny_params_dict
from uniclothdiff import seeds
from uniclothdiff.config import parse_params
from uniclothdiff.metrics import paired_difference
from uniclothdiff.planning.stage import DYNAMICS, PERCEPTION, tables

FINALS = {("ddm", "dpm", "gripper", 0.0): [40.0, 50.0, 60.0], ("gnn", "dpm", "gripper", 0.0): [60.0, 55.0, 80.0],
          ("ddm", "dpm", "hand", 0.0): [40.0, 50.0, 60.0], ("ddm", "dpm", "gripper", 1.0): [30.0, 50.0, 55.0]}


def trial(key, i, final, walked=0.0, stop="budget"):
    d, p, e, w = key
    return {"task": "pull", "index": i, "occlusion": "self", "dynamics": d, "perception": p, "embodiment": e,
            "spread_weight": w, "success": final < 45.0, "final_emd_mm": final, "stop": stop, "steps": 4,
            "walked_away_mm": walked}


@pytest.fixture
def plan():
    d = tiny_params_dict()
    d["plan"].update(occlusions=["self"], trials=3, variant_trials=3, uncertainty_weight=1.0, success_emd_mm=45.0)
    pp = parse_params(d).plan
    results = [trial(k, i, f, walked=10.0 if (k[0], i) == ("gnn", 2) else 5.0,  # 20% of 45 mm = 9 mm
                     stop="estimate" if f < 45.0 else "stall" if i == 1 else "budget")
               for k, finals in FINALS.items() for i, f in enumerate(finals)]
    others = [(dy, pe) for dy in DYNAMICS for pe in PERCEPTION if (dy, pe) not in (("ddm", "dpm"), ("gnn", "dpm"))]
    results += [trial((dy, pe, "gripper", 0.0), i, 70.0) for dy, pe in others for i in range(2)]  # two only
    return pp, tables(pp, "cloth", results, seed=7)


def test_the_final_emd_is_paired_by_trial_variant_minus_the_papers_system(plan):
    _, out = plan
    diffs = out["final_emd_differences"]
    gnn = diffs["gnn+dpm_minus_ddm+dpm"]
    assert gnn["difference"] == pytest.approx(15.0) and gnn["n"] == 3  # mean of 20, 5, 20
    assert 5.0 - 1e-9 <= gnn["ci95_lo"] < 15.0 < gnn["ci95_hi"] <= 20.0 + 1e-9  # within the pairs' range
    assert gnn == paired_difference([60.0, 55.0, 80.0], [40.0, 50.0, 60.0],
                                    seeds.bootstrap(7, "plan/final_emd/gnn+dpm_minus_ddm+dpm"))  # its own stream
    assert diffs["hand_minus_gripper"] == {"difference": 0.0, "ci95_lo": 0.0, "ci95_hi": 0.0, "n": 3}
    assert diffs["aware_minus_plain"]["difference"] == pytest.approx(-5.0)  # mean of -10, 0, -5
    assert diffs["transformer+dpm_minus_ddm+dpm"]["difference"] == pytest.approx(70.0 - 45.0)  # indices 0, 1
    assert diffs["transformer+dpm_minus_ddm+dpm"]["n"] == 2
    assert out["table3_differences"]["ddm+dpm_minus_gnn+dpm"]["difference"] == pytest.approx(1 / 3)  # success


def test_cells_count_why_trials_ended_and_the_trials_that_walked_away(plan):
    pp, out = plan
    cell = out["table2_task_occlusion"]["pull"]["all"]
    assert cell["stops"] == {"estimate": 1, "stall": 1, "budget": 1} and cell["mean_steps"] == 4.0
    assert cell["walked_away"] == 0 and out["table3_variants"]["gnn+dpm"]["walked_away"] == 1
    assert out["walked_away"] == {"trials": 1, "of": len(FINALS) * 3 + 8, "share_of_threshold": 0.2}
    assert not [v for v in _leaves(out) if isinstance(v, str)]  # DVC metrics: numbers only


def _leaves(d):
    for v in d.values():
        yield from _leaves(v) if isinstance(v, dict) else [v]
