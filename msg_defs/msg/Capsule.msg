# A capsule keep-out (an installed strut): all points within radius_m of segment a-b.
geometry_msgs/Point a                  # m, LVLH
geometry_msgs/Point b                  # m, LVLH
float64 radius_m                       # m, the strut's body radius: the planner keeps its
                                       # robot's centre radius_m + robot radius + safety
                                       # margin from the axis (as for KeepOut.msg)
