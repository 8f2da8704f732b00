# Seed Case 1 (§5.2) in real time over CAN: case1_constrained.yaml with mode realtime, and the actuation
# layer played by the CAN hardware bridge node (ehm.nodes.can_bridge) with the simulated valve ECU
# (python -m ehm.hardware.ecu, under SCHED_FIFO where permitted) behind the bus, as on a machine:
# valve frames, sensor frames, heartbeat and status of config/machine/can/single_cylinder_rig.dbc.
# Everything but `mode`, `name`, `description`, `actuation` and the controller's k3 (below) equals case1_constrained.yaml
# (tests/unit/test_can_freshness.py checks it).   scripts/run.py config/scenarios/case1_over_can.yaml
name: case1_over_can
description: "case 1 (C1, ARC) in real time over CAN: bridge node + simulated ECU on the loopback bus"
duration: 9.0
mode: realtime
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: cylinder
  machine: config/machine/single_cylinder_as_built.yaml   # as built, like case 1; the controller has the data sheet
  initial_position: [0.05]
  seed: 0
command:
  mode: profile
  reference_hold: soh
  profile:
    kind: point_to_point
    stroke: 0.5
    positions: [0.05, 0.40, 0.05]
    peak_velocity: 0.23        # m/s, exceeds the planner bound on purpose
    dwell: 1.0
    t_start: 0.5
planner:
  v_min: [-0.20]
  v_max: [0.20]
  a_min: [-1.0]
  a_max: [1.0]
controller:
  kind: arc
  # The bus adds about two 1 ms periods to the loop (sensor frame to the bridge's update, valve frame to the
  # ECU's step). With case 1's k3 = 30 1/s the ARC's force loop limit-cycles at that delay (offline, case 1
  # with the measurement and the command each held back one period: RMS(x - x_p) 2.5 mm, the spool
  # chattering between its limits; the first over-CAN runs: 2-16 mm); k3 = 20 keeps it stable up to four
  # extra periods (offline RMS 0.032 / 0.036 / 0.043 mm at 0 / 2 / 4 periods, limit cycle at 6).
  overrides: {k3: 20.0}
actuation:
  kind: can                    # the CAN bridge node in the actuation node's place
  ecu: simulated               # scripts/run.py starts the simulated ECU process (machine: a real one)
  ecu_fifo: 50                 # SCHED_FIFO priority of the ECU process (0: normal scheduler)
  bridge_fifo: 40              # SCHED_FIFO priority of the bridge node process (0: normal scheduler)
  can:                         # onto config/machine/single_cylinder.yaml can: (a real rig: socketcan can0)
    bus: {interface: ehm_loopback, channel: case1}
