# An impulsive manoeuvre.
float64 t_s                            # s since the target's periapsis passage (sim time)
geometry_msgs/Vector3 delta_v          # m/s, LVLH velocity change applied at t_s
