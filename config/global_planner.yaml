# global_planner parameters (lics.ros.planner_node.PlannerNodeConfig). SI units.
planner: astar         # astar (rolling costmap from the scans), reference (the world's path_N.npy; needs
                       # planner_options {worlds_dir: ..., world_idx: N}) or straight (straight segment)
fallback: straight     # used when the planner cannot be built
publish_period: 0.5    # s, the plan is republished at least this often
update_period: 0.05    # s, scans are integrated at most this often
goal_tolerance: 0.5    # m, the move_base action succeeds within this distance
planner_options: {}    # e.g. {inflation_radius: 0.3, replan_period: 0.5}
