# One executed impulsive burn of a robot. Published on /robot_<i>/burns.
std_msgs/Header header                 # frame_id "lvlh"; stamp = sim time of the burn
uint32 robot_id                        # robots numbered from 1
int32 task_index                       # AssemblyTask.index the robot was on, -1 when none
string purpose                         # planned, correction, station_keeping or stop
geometry_msgs/Vector3 delta_v          # m/s, LVLH velocity change executed (dispersed truth)
geometry_msgs/Vector3 delta_v_commanded  # m/s, LVLH velocity change commanded by the robot
float64[6] state                       # [x y z vx vy vz], m and m/s, LVLH, true state right after
