"""Model-predictive planning: informed CEM/MPPI over end-effector actions, simulated tasks, closed-loop trials.

Names are exported lazily (uniclothdiff.lazy): the serving path imports planning.planner without the
simulator that tasks and trials need."""
from ..lazy import lazy_exports

_EXPORTS = {
    **dict.fromkeys(["CostWeights", "plan_costs"], "costs"),
    **dict.fromkeys(["check_goal", "grasp_probabilities", "informed_direction"], "informed"),
    **dict.fromkeys(["Plan", "Planner", "PlannerConfig", "clip_actions", "planner_config"], "planner"),
    **dict.fromkeys(["TASKS", "execute_task", "landmarks", "task_moves"], "tasks"),
    **dict.fromkeys(["TrialSpec", "run_trial"], "trials"),
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
