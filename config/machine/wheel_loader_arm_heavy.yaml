# The wheel loader arm of wheel_loader_arm.yaml with a heavy payload (issue 15, scenario arm_heavy_reach):
# identical except payload_mass.
# Working arm of a small (~1.5 t) two-wheel loader: boom, arm and tool (tilt), each driven by one
# cylinder pinned between two adjacent bodies.
#
# ASSUMPTION: there is no public data on the seed paper's machine (Quimo two-wheel wheel loader, see
# /work/shared/research/ecosystem.md §5). Every number below is OUR plausible choice, sized like the
# open eXactMPC mini-excavator numbers (boom ~2.05 m / 227 kg, arm ~1.05 m / 130 kg, bucket ~0.57 m /
# 53 kg; ecosystem.md §3.1, §3.4). Link masses and inertias are NOT typed in: they are computed in code
# (ehm.kinematics.geometry.LinkSection) from the steel sections below (7800 kg/m³, seed §5.1).
#
# Frames and signs (planar, coordinates [x, z] in metres):
#   base_link : x forward, z up, origin on the ground below the front wheel axle.
#   boom frame: origin at the boom pivot O, x-axis from O towards the arm pin A.
#   arm frame : origin at the arm pin A,   x-axis from A towards the tool pin B.
#   tool frame: origin at the tool pin B,  x-axis from B towards the tool tip T (tool reference point).
#   The second axis of each frame is its x-axis turned +90 deg towards +z.
#   Joint angles q1 (boom vs frame), q2 (arm vs boom), q3 (tool vs arm) [rad] are measured from the
#   parent x-axis towards +z. Tool pitch = -(q1 + q2 + q3) (rotation about +y; positive = tip down).
#
# A cylinder's position x is its rod extension from fully retracted: pin-to-pin L = retracted_length + x,
# 0 <= x <= stroke. The cylinders are the joints' end stops, so the joint limits are the stroke images
# (ArmGeometry.joint_limits): boom q1 ~ [-35, 55] deg, arm q2 ~ [-150, -40] deg, tool q3 ~ [-90, 30] deg.
# The pins were placed (design: law of cosines with the triangle angle symmetric about 90 deg over the
# stroke) so that the moment arm dL/dq stays >= 0.07 m and >= ~0.4 of its maximum within the stroke.
# Not modelled: the cylinders' own masses, the tool four-bar linkage (the tilt cylinder drives the
# tool directly), link bends/offsets (links are straight beams, centre of mass at mid-length).

# Cylinder dimensions [m]; the anchor is reused below in geometry.cylinders (single source).
cylinders: &cylinders
  boom: {bore: 0.080, rod: 0.045, stroke: 0.45, retracted_length: 0.80}
  arm:  {bore: 0.063, rod: 0.036, stroke: 0.40, retracted_length: 0.72}
  tilt: {bore: 0.050, rod: 0.030, stroke: 0.30, retracted_length: 0.55}

geometry:
  cylinders: *cylinders
  boom_pivot: [-0.30, 1.30]     # O in base_link: behind and above the front axle (axle at z ~ 0.4 m)
  boom_length: 2.00             # O -> arm pin A
  arm_length: 1.00              # A -> tool pin B
  tool_length: 0.50             # B -> tool tip T
  mounts:
    boom:   # frame pin straight below the boom pivot; rod pin under the boom near its middle
      parent_pin: [-0.300, 0.973]   # base_link
      child_pin:  [0.982, -0.173]   # boom frame
      extension_increases_angle: true    # extending raises the boom
    arm:    # base on top of the boom, rod pin on the arm's tail behind the arm pin (excavator style)
      parent_pin: [1.256, 0.521]    # boom frame
      child_pin:  [-0.214, 0.124]   # arm frame
      extension_increases_angle: false   # extending curls the arm in (q2 decreases)
    tilt:   # base on top of the arm, rod pin on the tool's heel behind the tool pin
      parent_pin: [0.316, 0.121]    # arm frame
      child_pin:  [-0.060, 0.164]   # tool frame
      extension_increases_angle: false   # extending curls the tool in (q3 decreases)

inertia:
  steel_density: 7800.0         # kg/m³ (seed §5.1)
  gravity: 9.81                 # m/s², along -z
  # width: out of plane (y) [m]; height: in plane, across the link [m]; wall: box wall [m] (null = solid)
  boom: {width: 0.15, height: 0.25, wall: 0.010}    # welded box, ~119 kg
  arm:  {width: 0.12, height: 0.18, wall: 0.010}    # welded box, ~44 kg
  tool: {width: 0.60, height: 0.02, wall: null}     # 20 mm plate as the bucket/fork, ~47 kg
  payload_mass: 350.0           # kg: a heavy load (arm_heavy_reach, the machine tips at full reach), 7× the seed's 50 kg
  payload_point: [0.25, 0.08]   # tool frame [m]: mid-tool, just above the plate

machine:
  # Everything except the arm links, payload and counterweight (frame, wheels, engine, pump, cab).
  chassis_mass: 1100.0          # kg  -> ~1.5 t operating mass with arm and counterweight
  chassis_com: [-0.70, 0.60]    # base_link [m]: behind the front axle
  # Counterweight moved by the counterweight cylinder (seed §5.1); held still in the paper's cases.
  counterweight_mass: 200.0     # kg
  counterweight_base: [-1.20, 0.50]     # COM at x_cw = 0 [m]
  counterweight_direction: [-1.0, 0.0]  # unit vector: extending moves it rearwards
  counterweight_cylinder: {bore: 0.050, rod: 0.028, stroke: 0.40, retracted_length: 0.60}
  counterweight_position: 0.20  # held rod extension [m]
