# Keyboard teleop (scripts/teleop_keyboard.py): key speeds and how the twist is published.
# The command node's teleop mode integrates this twist (its own speed limits and timeout apply on top).
keyboard:
  linear_speed: 0.05        # m/s, initial tool speed of the w/s (x) and r/f (z) keys
  angular_speed: 0.10       # rad/s, initial tool pitch rate of the a/d keys
  speed_factor: 1.25        # -, multiplier per speed-up (t/+) or speed-down (g/-) key
  min_linear_speed: 0.005   # m/s
  max_linear_speed: 0.30    # m/s
  min_angular_speed: 0.01   # rad/s
  max_angular_speed: 0.50   # rad/s
publisher:
  topic: /ehm/cmd_vel       # geometry_msgs/TwistStamped
  frame_id: base_link
  repeat_rate: 10.0         # Hz, re-publish the current twist between key presses (0: only on keys)
