# Trajectory goals on the working arm (issue 17): the command layer in its `trajectory` mode executes
# FollowJointTrajectory goals. The two goals below are part of the scenario (submitted at their times
# `at`, so the offline loop and the lockstep graph run them alike); more goals come from the command
# node's action /command/follow_joint_trajectory (scripts/send_goal.py) or the topic
# /ehm/joint_trajectory while the graph runs. Joint space: the URDF's revolute joints [rad]; cylinder
# space: the rod extensions [m]. The tool starts at the square's corner of arm_square (q ≈ 0.464,
# -1.959, -0.006 rad; x ≈ 0.335, 0.290, 0.076 m).
name: arm_goal
description: "working arm, 50 kg payload: a joint-space goal (cubic, 2 points), then a cylinder-space goal back (quintic)"
duration: 12.0
mode: sim
rates: {control: 1000.0, planner: 100.0, command: 20.0}
plant:
  kind: arm
  machine: config/machine/wheel_loader_arm.yaml
  hydraulics: config/machine/wheel_loader_hydraulics.yaml
  initial_pose: [1.6, 0.7, 1.5]
  seed: 0
command:
  mode: trajectory
  reference_hold: soh
  trajectory:
    params_file: config/command/trajectory_goal.yaml
    goals:
      - at: 0.5
        goal:
          joint_names: [boom_joint, arm_joint, tilt_joint]
          points:
            - {time_from_start: 2.5, positions: [0.60, -1.80, 0.15], velocities: [0.04, 0.0, 0.0]}
            - {time_from_start: 5.0, positions: [0.70, -1.70, 0.05], velocities: [0.0, 0.0, 0.0]}
      - at: 7.0
        goal:
          joint_names: [boom, arm, tilt]
          points:
            - {time_from_start: 3.5, positions: [0.335, 0.290, 0.076], velocities: [0.0, 0.0, 0.0],
               accelerations: [0.0, 0.0, 0.0]}
planner:
  # per cylinder (boom, arm, tilt), as arm_square
  v_min: [-0.08, -0.12, -0.10]
  v_max: [0.08, 0.12, 0.10]
  a_min: [-0.5, -0.5, -0.5]
  a_max: [0.5, 0.5, 0.5]
  pump_flow_max: 7.5e-4
controller:
  kind: lightweight
