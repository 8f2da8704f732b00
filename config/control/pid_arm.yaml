# PID + velocity feed-forward baseline on the working arm's pressure-compensated sections (flow mode: the
# command is a flow [m³/s]); what a ros2_control user would run. Feed-forward = the areas (Q = A·ẋ_r);
# kp, ki: a position loop of 2 1/s and an integral of 1 1/s² per m of error, times the area (the loop a user
# would find stable on the lightly damped arm without pressure feedback, see config/control/lightweight.yaml).
pid:
  mode: flow
  cylinders:
    boom: {kp: 1.0053e-2, ki: 5.0265e-3, kd: 0.0, feedforward_extend: 5.02655e-3, feedforward_retract: 3.43612e-3, command_limit: 6.667e-4}
    arm:  {kp: 6.2345e-3, ki: 3.1173e-3, kd: 0.0, feedforward_extend: 3.11725e-3, feedforward_retract: 2.09937e-3, command_limit: 6.667e-4}
    tilt: {kp: 3.9270e-3, ki: 1.9635e-3, kd: 0.0, feedforward_extend: 1.96350e-3, feedforward_retract: 1.25664e-3, command_limit: 6.667e-4}
