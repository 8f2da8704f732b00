# Defaults of the trajectory-goal executor (ehm.command.trajectory_goal.TrajectoryGoalParams), used where a
# FollowJointTrajectory goal leaves a tolerance at 0. Per space: > 0 a tolerance, < 0 no limit.
trajectory_goal:
  # cylinder space [m], [m/s]. The arm's C1 tracks its plan to 0.2–0.5 mm RMS and the planner follows a
  # goal inside its bounds without lag, so a 5 mm path error means the arm is not following (blocked,
  # overloaded, a goal faster than the bounds' acceleration allows); 1 mm / 2 mm/s is "arrived, at rest".
  cylinder: {path_position: 0.005, path_velocity: -1.0, goal_position: 0.001, goal_velocity: 0.002}
  # joint space [rad], [rad/s]: the cylinders' moment arms are 0.07–0.33 m/rad over the strokes, so
  # 0.03 rad is 2–10 mm of rod, 0.005 rad 0.4–1.6 mm, 0.01 rad/s 0.7–3.3 mm/s.
  joint: {path_position: 0.03, path_velocity: -1.0, goal_position: 0.005, goal_velocity: 0.01}
  # [s] after the last point's time in which the goal tolerances must be met (the goal's 0 means this)
  goal_time_tolerance: 1.0
  # cancel / path violation / preemption stop: the planner's acceleration bounds times this, leaving 10 %
  # for the planner to absorb the step from the goal's acceleration to the braking one without lagging
  stop_deceleration_scale: 0.9
