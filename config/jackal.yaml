# lics_node on the real Jackal (UST-20LX: 1081 beams over 270°, resampled to the model's 720). SI units.
max_w: 3.14
lookahead: 1.0         # m: L = 1 m on the real robot (DESIGN §2)
laser_clip: 5.0
beams: 720
max_nan_fraction: 0.5
sector_half_angle: 1.5708
unknown_range: 1.0
min_valid_fraction: 0.02
stamp_tolerance: 0.2
jump_hold: 0.5
goal_tolerance: 0.5
safety_timeout: 0.1
rate: 20.0
trigger: scan
scan_timeout: 0.3
odom_timeout: 0.3
plan_timeout: 0.0      # move_base may publish the plan only once per goal
predicted_path_time: 1.0
