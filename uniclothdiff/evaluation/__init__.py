"""Held-out evaluation: perception and long-horizon dynamics tables, with every baseline.

    config.py      the `evaluate` section of params.yaml
    dynamics.py    rollout cases and the dynamics tables; perception.py the perception table
    scoring.py     MSE / Chamfer / EMD rows with their intervals; examples.py predictions for the report
    stage.py       the evaluate stage (evaluate_garment)

Import from the modules: the package imports none of them, so params validation (config.py) loads no model.
"""
