"""Model-predictive planning: informed CEM/MPPI over end-effector actions, simulated tasks, closed-loop trials."""
from .costs import CostWeights, plan_costs
from .informed import check_goal, grasp_probabilities, informed_direction
from .planner import Plan, Planner, PlannerConfig, clip_actions
from .tasks import TASKS, execute_task, landmarks, task_moves
from .trials import TrialSpec, run_trial

__all__ = ["CostWeights", "plan_costs", "check_goal", "grasp_probabilities", "informed_direction", "Plan", "Planner",
           "PlannerConfig", "clip_actions", "TASKS", "execute_task", "landmarks", "task_moves", "TrialSpec",
           "run_trial"]
