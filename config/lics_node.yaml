# lics_node parameters (lics.ros.lics_node.NodeConfig; every field documented there). SI units.
max_w: 3.14            # rad/s
lookahead: 2.0         # m, local-goal distance L (2 m in simulation)
laser_clip: 5.0        # m, returns beyond this count as no return (the model was trained with 5 m)
beams: 720             # scans with another beam count are min-pooled to this many
max_nan_fraction: 0.5  # more beams without data (NaN, 0, < range_min) than this in the front sector stops the robot
sector_half_angle: 1.5708  # rad, that sector: +-90 deg about straight ahead
unknown_range: 1.0     # m, a beam without data reads as an obstacle this near (or as near as its neighbours)
min_valid_fraction: 0.02  # fewer valid returns than this, right after a scan with many: blind / covered -> stop
stamp_tolerance: 0.2   # s, scans / odometry stamped further ahead of the clock are dropped (older than the timeouts too)
odom_jump_speed: 0.0   # m/s, faster pose steps are odometry jumps (0: 1.5 max_v + 0.5)
odom_jump_turn_rate: 0.0  # rad/s (0: 1.5 max_w + 1)
jump_hold: 0.5         # s of consistent odometry after a jump before driving on
goal_tolerance: 0.5    # m, stop at the goal (0: never)
safety_timeout: 0.1    # s, no heartbeat from the safety check for this long: it is gone (zero on /cmd_vel)
rate: 20.0             # Hz
trigger: scan          # step on scan arrival (lowest latency); 'timer' steps from a timer
scan_timeout: 0.5      # s
odom_timeout: 0.5      # s
plan_timeout: 10.0     # s (0: a plan never goes stale, for move_base configured to plan once per goal)
predicted_path_time: 1.0  # s of the arc on /lics/predicted_path
