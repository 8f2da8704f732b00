# Seed Case 2 (§5.2, Fig. 5.4): anti-disturbance test. A 1 kN external force steps onto the rod at
# t = 2 s while the cylinder follows a smooth periodic trajectory; C1 (ARC, adaptive) against C2 (DRC: the
# same law with the adaptation off). C1's load estimate converges to the new load and its error vanishes;
# C2 keeps a residual error.
# The profile is our choice (the paper gives none): a slow sine (period 8 s, peak 0.079 m/s), so that the
# tracking error the motion itself causes stays small against the disturbance response. At period 4 s
# (0.157 m/s) the ARC load estimate carries a motion-correlated bias of several hundred N from the rig's
# 120 rad/s spool dynamics, which the seed's controller model (u proportional to the spool) does not contain.
name: case2_disturbance
description: "single cylinder, 1 kN step at t = 2 s, C1 (ARC) vs C2 (DRC)"
duration: 6.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: cylinder
  machine: config/machine/single_cylinder_as_built.yaml   # as built; the controller has the data sheet
  initial_position: [0.25]
  force_profile:
    - {kind: step, amplitude: 1000.0, start_time: 2.0}   # N, positive pushes the rod out
  seed: 0
command:
  mode: profile
  reference_hold: soh
  profile:
    kind: sine
    stroke: 0.5
    offset: 0.25
    amplitude: 0.10
    period: 8.0
    ramp_time: 1.0
    t_start: 0.0
planner:
  v_min: [-0.20]
  v_max: [0.20]
  a_min: [-1.0]
  a_max: [1.0]
controller:
  kind: arc
variants:
  C1: {controller: {kind: arc}}
  C2: {controller: {kind: drc}}
