"""Trajectory-planning layer: discrete nonlinear-filter planner, pump-flow coupling, synchronisation.

Pure Python/numpy, no ROS import.  Use :meth:`NonlinearFilterPlanner.from_params` with
:class:`PlannerParams` (loaded via ``ehm.config``).
"""

from ehm.planning.flow_budget import FlowBudget
from ehm.planning.nonlinear_filter import (
    NonlinearFilterPlanner,
    acceleration_box,
    desired_acceleration,
    filter_acceleration,
)
from ehm.planning.params import PlannerParams
from ehm.planning.synchronisation import StraightLineMove

__all__ = [
    "FlowBudget",
    "NonlinearFilterPlanner",
    "PlannerParams",
    "StraightLineMove",
    "acceleration_box",
    "desired_acceleration",
    "filter_acceleration",
]
