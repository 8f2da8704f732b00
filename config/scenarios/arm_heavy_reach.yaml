# A heavy load carried out to full reach (issue 15, seed §5.1's stability task): 350 kg on the tool
# (config/machine/wheel_loader_arm_heavy.yaml), the tool point driven from x = 1.6 m straight out to
# x = 2.4 m at z = 0.7 m. The static tipping moment about the front axle rises from -2.4 kN m to about
# +0.9 kN m there: the machine would tip. With planner.tipping_reserve the planner keeps −M ≥ 1.5 kN m:
# the reference governor (ehm.planning.constrained.TippingGovernor) stops the reach where the reserve
# is used up, and the tipping margin bounds the accelerations that would raise the moment. The
# counterweight stays where the machine description holds it: the constraint is on the planned motion.
# C1_unconstrained: the same run without the tipping constraint (the planned motion reaches the pose
# where the machine tips).
name: arm_heavy_reach
description: "working arm, 350 kg payload carried out to full reach; the tipping margin as a planner constraint"
duration: 8.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: arm
  machine: config/machine/wheel_loader_arm_heavy.yaml
  hydraulics: config/machine/wheel_loader_hydraulics.yaml
  initial_pose: [1.6, 0.7, 1.5]
  seed: 0
command:
  mode: task
  reference_hold: soh
  task:
    interpolation: smooth
    waypoints: [[0.0, 1.6, 0.7, 1.5], [1.0, 1.6, 0.7, 1.5], [5.0, 2.4, 0.7, 1.5], [8.0, 2.4, 0.7, 1.5]]
planner:
  bounds: machine
  v_min: [-0.2, -0.2, -0.2]
  v_max: [0.2, 0.2, 0.2]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  tipping_reserve: 1500.0        # N m
controller:
  kind: lightweight
variants:
  C1: {}
  C1_unconstrained: {planner: {tipping_reserve: null}}
