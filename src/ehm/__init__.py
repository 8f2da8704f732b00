"""ehm: automation framework for electro-hydraulic mobile machines (plan, control, simulate, analyse)."""

__version__ = "0.1.0"
