# A spherical keep-out zone, static or moving (another robot's committed trajectory).
# Static: one centre and no times. Moving: centres at times_s, linearly interpolated
# between samples; before the first / after the last time the end centre holds.
string label                           # e.g. "obstacle_1", "robot_2"
float64 radius_m                       # m, keep-out radius (already padded by the sender)
float64[] times_s                      # s sim time of each centre (empty: static)
geometry_msgs/Point[] centers          # m, LVLH
