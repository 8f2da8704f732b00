# Seed §4.2's second form on the arm case (same scenario name, so the report judges it as the arm square):
# the valve block with downstream (post-) compensators — flow sharing, the flow set by the spool whatever
# the section's load pressure while the pump holds its margin — and the lightweight controller sending the
# actuator velocity of eq. (4.15) as the valve input (compensation: downstream, command mode "velocity").
# Everything else as config/scenarios/arm_square.yaml (the paper case, upstream compensators, Q = v·A).
name: arm_square
description: "working arm, 50 kg payload, 12 s square; downstream-compensated sections, lightweight velocity input"
duration: 14.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: arm
  machine: config/machine/wheel_loader_arm.yaml
  hydraulics: config/machine/wheel_loader_hydraulics.yaml
  overrides:
    compensator: {kind: downstream}   # Δp_c = 10 bar across every meter-in edge (< the 20 bar pump margin)
  initial_pose: [1.6, 0.7, 1.5]
  seed: 0
command:
  mode: task
  reference_hold: soh
  task:
    interpolation: smooth
    square: {corner_x: 1.6, corner_z: 0.7, side_x: 0.5, side_z: 0.5, pitch: 1.5, leg_time: 3.0, t_start: 1.0}
planner:
  v_min: [-0.08, -0.12, -0.10]
  v_max: [0.08, 0.12, 0.10]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  pump_flow_max: 7.5e-4
controller:
  kind: lightweight
  overrides: {compensation: downstream}
variants:
  C1_downstream: {controller: {kind: lightweight, overrides: {compensation: downstream}}}
