# Tolerance of one joint or cylinder of an ehm_msgs/action/FollowJointTrajectory goal; the same fields
# as control_msgs/msg/JointTolerance. Units are those of the goal's space (see the action): [m], [m/s]
# in cylinder space, [rad], [rad/s] in joint space.
# Each value: > 0 is the tolerance, 0 means the executor's default, < 0 means no limit.
string name
float64 position
float64 velocity
# Accelerations are not measured (the actuation layer reports position and velocity only), so a goal
# with an acceleration tolerance > 0 is refused (INVALID_GOAL); 0 or < 0 is accepted and not checked.
float64 acceleration
