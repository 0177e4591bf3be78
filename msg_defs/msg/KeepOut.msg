# A spherical keep-out zone, static or moving (another robot's committed trajectory).
# Static: one centre and no times. Moving: centres at times_s, linearly interpolated
# between samples; before the first / after the last time the end centre holds.
# radius_m is the radius of the BODY to avoid: the planner keeps its own robot's centre at
# least radius_m + its robot radius + its safety margin (plus its sampling pad) from the
# centre, and its exhaust plume out of the sphere itself. An obstacle is sent with its body
# radius; another robot with min_separation - robot radius - safety margin + pad (the
# coordinator's keep_out_pad_m), so that the planner keeps robot centres min_separation +
# pad apart (truss_assembly/core/coordination.py).
string label                           # e.g. "obstacle_1", "robot_2"
float64 radius_m                       # m, body radius (see above)
float64[] times_s                      # s sim time of each centre (empty: static)
geometry_msgs/Point[] centers          # m, LVLH
