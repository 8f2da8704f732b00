"""Hardware layer (no ROS import): the CAN bridge core, its DBC codec and safety logic, and a simulated
ECU that puts the simulated plant behind the bus.

- :mod:`ehm.hardware.config`: the ``can:`` section of a machine file (mapping, timeouts, safety).
- :mod:`ehm.hardware.e2e`: CRC-8 checksum and rolling counter of every frame.
- :mod:`ehm.hardware.codec`: DBC frames <-> valve currents and sensor samples (cantools).
- :mod:`ehm.hardware.safety`: the bridge's state machine and diagnostics.
- :mod:`ehm.hardware.link`: python-can bus, bus state, reconnection.
- :mod:`ehm.hardware.bridge`: the bridge core a node drives (:class:`CanBridge`).
- :mod:`ehm.hardware.ecu`: the simulated ECU (``python -m ehm.hardware.ecu``).
- :mod:`ehm.hardware.loopback`: a CAN bus between processes of one host (UDP on 127.0.0.1).
- :mod:`ehm.hardware.replay`: a recorded CAN log replayed into the decoder.
- :mod:`ehm.hardware.freshness`: the share of control periods with fresh sensor data.
- :mod:`ehm.hardware.launch`: what a run over CAN needs (the scenario's bridge, the ECU process, SCHED_FIFO).
- :mod:`ehm.hardware.bench`: real-time measurements (the bridge core against the ECU; case 1 over CAN).

The ROS node is :mod:`ehm.nodes.can_bridge` (scenario ``actuation.kind: can``).
"""
