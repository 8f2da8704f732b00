# How the machine is drawn in its URDF (ehm.description.tree.VisualParams) and in the markers
# (ehm.description.markers.MarkerParams). Colours are r, g, b, a in [0, 1].
visual:
  materials:
    steel:   [0.95, 0.70, 0.10, 1.0]   # boom, arm, tool: loader yellow
    barrel:  [0.25, 0.25, 0.28, 1.0]   # cylinder barrels, drawn at the bore diameter
    rod:     [0.80, 0.82, 0.85, 1.0]   # chromed rods, drawn at the rod diameter and the stroke's length
    payload: [0.55, 0.35, 0.20, 1.0]
  payload_radius: 0.08                 # m, sphere drawn at the payload point (the plant's point mass)
markers:
  # a cylinder within this distance of either end of its stroke is drawn in the end-stop colour
  end_stop_warning: 0.005              # m
  end_stop_colour: [0.90, 0.20, 0.10, 1.0]
  measured_path_colour: [0.10, 0.60, 0.90, 1.0]
  desired_path_colour: [0.20, 0.85, 0.30, 0.8]
  path_width: 0.01                     # m, line width of the tool paths
  path_points: 2000                    # most recent tool-tip positions kept per path
  path_spacing: 0.002                  # m, a new point is kept once the tip moved this far
  # tipping state: the effective centre of mass (static + d'Alembert moment / weight) behind the front
  # axle by >= this margin is "stable", by less "warning", in front of it (or on it) "tipping"
  tipping_warning_margin: 0.10         # m
  stable_colour:  [0.20, 0.80, 0.20, 1.0]
  warning_colour: [0.95, 0.80, 0.10, 1.0]
  tipping_colour: [0.90, 0.10, 0.10, 1.0]
  centre_of_mass_radius: 0.06          # m, the sphere drawn at the centre of mass on the ground
  axle_half_width: 0.7                 # m, half length of the line drawn along the front axle (tipping line)
# How often the description node publishes (ehm.description.view.PublishRates): /joint_states and /tf,
# and the MarkerArray, in [Hz] of the graph's clock (sim time in lockstep). The states come from
# /ehm/cylinder_states/planner_rate, so joint_states can be at most the planner rate (100 Hz).
publishing:
  joint_states: 50.0
  markers: 10.0
