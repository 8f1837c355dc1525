"""Global planning on grids: clearance from an occupancy mask, A*, and subgoals for the policy.

A bottom layer (numpy and numba only, no other twinnav import), so that the simulator's suite,
the twin and the scripted operator can all use it. See docs/PLANNER.md.
"""

from twinnav.planning.astar import plan_on_grid
from twinnav.planning.global_planner import GlobalPlanner, PlannerConfig, PlannerStep
from twinnav.planning.grid import GridSpec, clearance_from_mask, path_clear

__all__ = [
    "GlobalPlanner",
    "GridSpec",
    "PlannerConfig",
    "PlannerStep",
    "clearance_from_mask",
    "path_clear",
    "plan_on_grid",
]
