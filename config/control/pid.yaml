# PID + velocity feed-forward baseline (what a ros2_control user would run), spool mode on the rig.
# Tuning (scripts/bench_control.py --tune-pid reproduces it): the feed-forward is identified on the
# plant as a user would on the machine (constant command ±0.3 for 0.3 s, K_ff = |u|/|ẋ|, per
# direction); kp, ki then chosen by grid search kp ∈ {20..640}, ki/kp ∈ {0, 2, 10} for the lowest
# RMS error on the bench reference (0.15 ↔ 0.35 m, 0.2 m/s peak) without disturbance.
pid:
  mode: spool
  cylinders:
    cylinder:
      kp: 320.0                  # 1/m   (u per m of position error)
      ki: 3200.0                 # 1/(m·s)
      kd: 0.0                    # s/m
      feedforward_extend: 3.285  # s/m   (u per m/s, identified: 0.304 m/s per unit command)
      feedforward_retract: 3.761 # s/m   (0.266 m/s per unit command)
      command_limit: 1.0
