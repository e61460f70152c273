# lics_node on the real Jackal (UST-20LX: 1081 beams over 270°, resampled to the model's 720). SI units.
max_w: 3.14
lookahead: 1.0         # m: L = 1 m on the real robot (DESIGN §2)
laser_clip: 5.0
beams: 720
max_nan_fraction: 0.5
rate: 20.0
trigger: scan
scan_timeout: 0.3
odom_timeout: 0.3
plan_timeout: 0.0      # move_base may publish the plan only once per goal
predicted_path_time: 1.0
