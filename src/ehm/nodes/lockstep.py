"""Per-tick input buffering for the lockstep graph: moved to :mod:`ehm.sim.ticking` (ROS-free, used by the
node adapter); re-exported here for existing imports."""

from ehm.sim.ticking import LayerTicker, TickInputs  # noqa: F401
