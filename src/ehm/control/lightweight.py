"""Lightweight controller for pressure-compensated valves (seed eqs 4.15–4.16); see :mod:`ehm.control.flow`."""

from ehm.control.flow import FlowCylinderModel, LightweightController, LightweightParams

__all__ = ["FlowCylinderModel", "LightweightController", "LightweightParams"]
