"""Model-predictive planning: informed CEM/MPPI over end-effector actions, simulated tasks, closed-loop trials.

    costs.py     weighted MSE + Chamfer to the goal + smoothness (+ sample spread)
    informed.py  informed grasp and direction, goal checks, the held-vertex rule
    planner.py   CEM / MPPI (Planner, PlannerConfig, planner_config from the plan params)
    tasks.py     landmarks and scripted task moves (simulator)
    trials.py    closed-loop trials in the simulator; stage.py the plan stage

Import from the modules: the package imports none of them, so the serving path (costs, informed,
planner) does not load the simulator that tasks and trials need.
"""
