# lics/SafetyCheckNodelet parameters (the same names as lics.safety.SafetyConfig). SI units.
length: 0.508          # m, footprint along x (Jackal bumper to bumper), centred on base_link
width: 0.430           # m, footprint along y (wheels included)
margin: 0.03           # m, added to every side
horizon: 0.5           # s, Δt: a command must be collision-free this long, else it is steered or scaled down
stop_ttc: 0.15         # s, below this time to collision the arc is blocked: rotate, back up or stop
rotate_min_w: 0.1      # rad/s, recovery rotates in place only if the command turns at least this fast
backup_speed: 0.2      # m/s, recovery backing-up speed (0 disables)
backup_clearance: 0.05 # m, back up only when an obstacle is closer than this ahead
steer_range: 1.0       # rad/s, a blocked arc becomes the nearest free one this far in ω at the same v (0: off)
steer_step: 0.1        # rad/s, ω spacing of the candidate arcs
max_range: 5.0         # m, farther returns are ignored
min_valid_fraction: 0.02  # fewer valid returns than this fraction of the beams, right after a scan with many: blind -> stop
base_frame: base_link
scan_timeout: 0.2      # s, watchdog: no scan for this long -> zero velocity
cmd_timeout: 0.15      # s, watchdog: no command for this long (3 periods at 20 Hz) -> zero velocity
watchdog_rate: 50.0    # Hz (also the rate of ~heartbeat)
stamp_tolerance: 0.2   # s, scans stamped further ahead of the clock are dropped (older than scan_timeout too)
