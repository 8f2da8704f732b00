# Teleoperation of the working arm in real time: the command node integrates the tool twist from
# /ehm/cmd_vel (scripts/teleop_keyboard.py or any TwistStamped publisher), clips it to the speed limits and
# the workspace box, and the rest of the graph runs on wall-clock timers. Stop with Ctrl-C.
name: teleop
description: "working arm, real time, tool velocity from /ehm/cmd_vel"
duration: 3600.0
mode: realtime
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: arm
  machine: config/machine/wheel_loader_arm.yaml
  hydraulics: config/machine/wheel_loader_hydraulics.yaml
  initial_pose: [1.6, 0.7, 1.5]
  seed: 0
command:
  mode: teleop
  reference_hold: foh          # not soh: an operator stop would be extrapolated as a deceleration past rest
  teleop:
    max_speed_x: 0.15          # m/s
    max_speed_z: 0.15          # m/s
    max_pitch_rate: 0.3        # rad/s
    timeout: 0.5               # s without /ehm/cmd_vel -> hold the pose
    # Teleop runs in real time, where the shipped lightweight gains (kp 4, kv 0.1, pressure feedback: stable
    # at the 27 hold poses of scripts/stability_map.py in lockstep) limit-cycle: in the in-process
    # real-time graph the tool kept moving 47-74 mm per 0.3 s after the teleop timeout
    # (tests/integration/test_graph.py::test_teleop_in_real_time_moves_the_tool_forward). Until the real-time
    # path holds its periods (issue 14), teleop keeps the earlier gains (kp 2, no kv, no pressure
    # feedback) and the box where they were seen stable (far out and high, x 2.4, z 1.4, they limit-cycle).
    workspace: {x_min: 0.8, x_max: 2.3, z_min: 0.0, z_max: 1.2, pitch_min: 0.0, pitch_max: 3.0}
planner:
  v_min: [-0.08, -0.12, -0.10]
  v_max: [0.08, 0.12, 0.10]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  pump_flow_max: 7.5e-4
controller:
  kind: lightweight
  overrides: {kp: 2.0, kv: 0.0, pressure_damping: 0.0}   # see command.teleop.workspace
