"""Motion-control layer (no ROS import): ARC (C1), DRC (C2), lightweight, open-loop (C3), PID.

Use :func:`make_controller` with a section of ``config/control/*.yaml``; every controller has
``names``, ``kind``, ``mode``, ``parameter_names``, ``reset(meas)`` and ``update(ref, meas, dt)``
returning a :class:`ControllerOutput` (never raising inside the loop). :class:`ReferencePropagator`
extrapolates the latest planned sample to the control tick.
"""

from ehm.control.arc import (PARAMETER_NAMES, AdaptiveRobustController, ArcCylinderModel, ArcParams,
                             arc_terms)
from ehm.control.base import ControllerOutput
from ehm.control.factory import KINDS, make_controller
from ehm.control.flow import (FlowCylinderModel, LightweightController, LightweightParams,
                              OpenLoopFeedforward, OpenLoopParams)
from ehm.control.pid import PidController, PidGains, PidParams
from ehm.control.reference import ReferencePropagator

__all__ = ["PARAMETER_NAMES", "AdaptiveRobustController", "ArcCylinderModel", "ArcParams", "arc_terms",
           "ControllerOutput", "KINDS", "make_controller", "FlowCylinderModel", "LightweightController",
           "LightweightParams", "OpenLoopFeedforward", "OpenLoopParams", "PidController", "PidGains",
           "PidParams", "ReferencePropagator"]
