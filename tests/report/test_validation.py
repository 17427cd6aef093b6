"""The report's validation-against-test table: the validation rollouts beside the test's rows, and whether
validation orders the methods as the test does."""
from types import SimpleNamespace

from uniclothdiff.registry import dynamics_models
from uniclothdiff.report.validation import validation_table


def _garment(val: dict, test: dict, name="cloth"):
    refs = dynamics_models(name)
    training = {ref: {"val_rollout_gt_mse_m2": val[role][0] * 1e-6, "val_rollout_perceived_mse_m2": val[role][1] * 1e-6,
                      "val_rollout_gt_no_motion_mse_m2": 9e-3, "val_rollout_perceived_no_motion_mse_m2": 1e-2}
                for role, ref in refs.items()}
    table = lambda k: {"methods": {**{role: {"mse_mm2": {"mean": test[role][k]}} for role in refs},  # noqa: E731
                                   "no_motion": {"mse_mm2": {"mean": 9000.0 + k}}}}
    return SimpleNamespace(name=name, training=training, dynamics={"dynamics_gt": table(0), "dynamics_perceived": table(1)})


def test_the_table_reports_both_histories_and_whether_validation_ranks_as_the_test():
    val = {"ddm": (4000, 9000), "transformer": (4200, 20000), "gnn": (4300, 7000)}
    test = {"ddm": (4400, 12000), "transformer": (4500, 18000), "gnn": (4600, 11000)}
    text = validation_table({"cloth": _garment(val, test)})
    assert "| cloth | **DDM** | 4000 | 4400 | 9000 | 12000 |" in text.replace(",", "")
    assert "| cloth | No motion (reference) | 9000 | 9000 | 10000 | 9001 |" in text.replace(",", "")
    # True histories: ddm < transformer < gnn in both; perceived: gnn < ddm < transformer in validation,
    # gnn < ddm < transformer in the test as well.
    assert "true histories: validation orders the methods as the test does" in text
    assert "perceived histories: validation orders the methods as the test does" in text
    swapped = {**test, "ddm": (4400, 19000)}
    assert "perceived histories: validation does not order the methods as the test does" in validation_table(
        {"cloth": _garment(val, swapped)})


def test_models_without_validation_rollouts_give_na_and_no_ranking_line():
    refs = dynamics_models("cloth")
    r = SimpleNamespace(name="cloth", training={ref: {} for ref in refs.values()},
                        dynamics={k: {"methods": {**{role: {"mse_mm2": {"mean": 1.0}} for role in refs},
                                                  "no_motion": {"mse_mm2": {"mean": 2.0}}}}
                                  for k in ("dynamics_gt", "dynamics_perceived")})
    text = validation_table({"cloth": r})
    assert "n/a" in text and "orders" not in text
