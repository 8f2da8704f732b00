# The square of arm_square in 8 s (2 s per side) with the bounds derived from the machine (issue 15):
# the planner's bounds in force are recomputed every planner tick from the sections' rated flows over
# the areas they meter (asymmetric: boom +0.0995 / -0.1019 m/s, arm +0.1347 / -0.1429 m/s, tilt
# +0.1681 / -0.1910 m/s), the LS pump's 7.5e-4 m³/s shared by the sections, the force margin at the
# measured chamber pressures and the tipping margin. At this speed the arm cylinder needs more than its
# section delivers and the three sections together more than the pump: the constraints bind.
# With the shipped 45 L/min pump the planned demand peaks at 7.0e-4 of 7.5e-4 m³/s; the pump36 variants
# fit a documented smaller pump (36 L/min = 6.0e-4 m³/s, plant and planner alike), where the three
# sections together want more than it gives: C1 with the coupled pump budget vs C1 without it (each
# section alone: the pump then saturates in the plant instead). C1_jerk: the jerk-limited planner.
name: arm_square_8s
description: "working arm, 50 kg payload, 8 s square, machine-derived bounds; C1 with / without the pump budget, third order"
duration: 10.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: arm
  machine: config/machine/wheel_loader_arm.yaml
  hydraulics: config/machine/wheel_loader_hydraulics.yaml
  initial_pose: [1.6, 0.7, 1.5]
  seed: 0
command:
  mode: task
  reference_hold: soh
  task:
    interpolation: smooth
    square: {corner_x: 1.6, corner_z: 0.7, side_x: 0.5, side_z: 0.5, pitch: 1.5, leg_time: 2.0, t_start: 1.0}
planner:
  bounds: machine
  # caps (outer envelope); the velocity caps lie above the sections' bounds, which therefore act
  v_min: [-0.2, -0.2, -0.2]
  v_max: [0.2, 0.2, 0.2]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  tipping_reserve: 2000.0        # N m: keep −M ≥ 2 kN m (the empty machine at this pose has ≈ 9 kN m)
controller:
  kind: lightweight
variants:
  C1: {}
  C1_pump36:
    plant: {overrides: {pump: {max_flow: 6.0e-4}}}
    planner: {pump_flow_max: 6.0e-4}
  C1_pump36_uncoupled:
    plant: {overrides: {pump: {max_flow: 6.0e-4}}}
    planner: {pump_flow_max: 6.0e-4, pump_budget: false}
  C1_jerk: {planner: {order: 3, j_min: [-5.0, -5.0, -5.0], j_max: [5.0, 5.0, 5.0]}}
