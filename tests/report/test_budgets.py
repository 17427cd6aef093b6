"""report/budgets.py: each trained model's parameters, steps, selected checkpoint and training FLOPs."""
from types import SimpleNamespace

from uniclothdiff.registry import models_of
from uniclothdiff.report.budgets import _count, budget_table


def test_the_budget_table_has_a_row_per_model_with_its_selected_step_and_flops():
    training = {ref: {"parameters": 1_234_567, "steps": 250, "batch_size": 8, "train_flops": 4.2e13,
                      "selected_step": 200 if ref.kind == "ddm" else None} for ref in models_of("cloth")}
    text = budget_table({"cloth": SimpleNamespace(name="cloth", training=training)})
    rows = [line for line in text.splitlines()[2:]]
    assert len(rows) == len(models_of("cloth"))
    ddm = next(line for line in rows if "**DDM**" in line)
    assert "| 1.23 M |" in ddm and "| 250 x 8 |" in ddm and "| 200 |" in ddm and "| 42 T |" in ddm
    gnn = next(line for line in rows if "GNN" in line)
    assert "| last |" in gnn


def test_counts_in_engineering_units():
    assert (_count(None), _count(512), _count(1500), _count(2.5e9), _count(3e15)) == ("n/a", "512", "1.5 k",
                                                                                      "2.5 G", "3 P")
