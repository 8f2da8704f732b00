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
    # no workspace box: the teleop workspace is the reachable workspace (the IK clips to it). The
    # lightweight controller holds without a limit cycle at all 27 poses of scripts/stability_map.py
    # --per-axis 3 (strokes' corners, face and edge centres; largest amplitude 0.015 mm, README)
planner:
  v_min: [-0.08, -0.12, -0.10]
  v_max: [0.08, 0.12, 0.10]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  pump_flow_max: 7.5e-4
controller:
  kind: lightweight
