# Seed Case 1 (§5.2, Fig. 5.3): constrained planning + ARC (C1) on the proportional-valve cylinder.
# The desired trajectory x_d is an out-and-back rest-to-rest move whose peak velocity is 0.23 m/s;
# the planner's velocity bound is 0.20 m/s, so x_p runs at the bound, lags, and then converges to x_d.
name: case1_constrained
description: "single cylinder, C1 (ARC), planner v_max = 0.20 m/s against x_d peaking at 0.23 m/s"
duration: 9.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: cylinder
  machine: config/machine/single_cylinder_as_built.yaml   # as built; the controller has the data sheet
  initial_position: [0.05]
  seed: 0
command:
  mode: profile
  reference_hold: soh          # x_d extrapolated with ẋ_d and the ẍ_d of the last two setpoints (ehm.sim.layers)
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
