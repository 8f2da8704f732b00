# Baseline of the arm case (same scenario name): the flow-mode PID (config/control/pid_arm.yaml).
# The paper case itself: config/scenarios/arm_square.yaml.
# Seed §5.3 (Figs. 5.5, 5.6): the working arm with a 50 kg payload drives its tool point around a square
# in 12 s. The command layer samples the task path at 20 Hz through the IK (discrete setpoints x_d),
# the planner shapes them at 100 Hz under per-cylinder velocity/acceleration bounds and the pump's flow
# budget, and the motion layer runs the lightweight controller (C1 here: feedforward + P on the
# pressure-compensated sections, seed §4.2) or the open-loop feedforward baseline C3.
name: arm_square
description: "working arm, 50 kg payload, 12 s square of the tool point; C1 (lightweight) vs C3 (open loop)"
duration: 14.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: arm
  machine: config/machine/wheel_loader_arm.yaml          # geometry, masses, 50 kg payload, cylinders
  hydraulics: config/machine/wheel_loader_hydraulics.yaml  # LS pump, compensators, sections
  initial_pose: [1.6, 0.7, 1.5]                          # tool at the square's first corner [m, m, rad]
  seed: 0
command:
  mode: task
  reference_hold: soh
  task:
    interpolation: smooth       # smooth timing per leg: continuous velocity, at rest in the corners
    square: {corner_x: 1.6, corner_z: 0.7, side_x: 0.5, side_z: 0.5, pitch: 1.5, leg_time: 3.0, t_start: 1.0}
planner:
  # per cylinder (boom, arm, tilt): the square needs at most 0.049 / 0.093 / 0.058 m/s
  v_min: [-0.08, -0.12, -0.10]
  v_max: [0.08, 0.12, 0.10]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  pump_flow_max: 7.5e-4          # m³/s, the LS pump's maximum (config/machine/wheel_loader_hydraulics.yaml)
controller:
  kind: lightweight
variants:
  PID: {controller: {kind: pid, params_file: config/control/pid_arm.yaml}}
