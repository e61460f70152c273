# barn_sim parameters (lics.ros.sim_node.SimNodeConfig). SI units.
physics_rate: 100.0    # Hz of simulated time
odom_rate: 50.0        # Hz
cmd_timeout: 0.25      # s, the base stops when no command arrives for this long (as the Jackal's controller)
scan_noise: 0.001      # m
beams: 720
clock_start: 1.0       # s
laser_x: 0.055         # m
laser_z: 0.24          # m
obstacles_rate: 10.0   # Hz of simulated time: the moving obstacles' MarkerArray (DynaBARN worlds)
obstacles_topic: /lics/obstacles
