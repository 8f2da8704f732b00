"""Open-loop feed-forward baseline C3 (Q = ẋ_r·A); see :mod:`ehm.control.flow`."""

from ehm.control.flow import FlowCylinderModel, OpenLoopFeedforward, OpenLoopParams

__all__ = ["FlowCylinderModel", "OpenLoopFeedforward", "OpenLoopParams"]
