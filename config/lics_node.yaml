# lics_node parameters (lics.ros.lics_node.NodeConfig; every field documented there). SI units.
max_w: 3.14            # rad/s
lookahead: 2.0         # m, local-goal distance L (2 m in simulation)
laser_clip: 5.0        # m, returns beyond this count as no return (the model was trained with 5 m)
beams: 720             # scans with another beam count are min-pooled to this many
max_nan_fraction: 0.5  # a scan with more NaN beams than this stops the robot
rate: 20.0             # Hz
trigger: scan          # step on scan arrival (lowest latency); 'timer' steps from a timer
scan_timeout: 0.5      # s
odom_timeout: 0.5      # s
plan_timeout: 10.0     # s (0: a plan never goes stale, for move_base configured to plan once per goal)
predicted_path_time: 1.0  # s of the arc on /lics/predicted_path
