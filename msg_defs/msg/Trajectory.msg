# A robot's planned impulsive transfer (paper section 4). Published on /robot_<i>/trajectory
# when the coordinator commits it. States are [x y z vx vy vz] in m and m/s, LVLH.
std_msgs/Header header                 # frame_id "lvlh"
uint32 robot_id                        # robots numbered from 1
int32 task_index                       # AssemblyTask.index this transfer serves (-1: none)
float64 t_start_s                      # s sim time of departure
float64 t_end_s                        # s sim time of arrival
float64[6] start_state                 # m and m/s, LVLH: state at t_start_s
float64[6] goal_state                  # m and m/s, LVLH: state required at t_end_s
Impulse[] impulses                     # all burns, including the final velocity match
float64[] sample_times_s               # s, times of sampled states along the arc
float64[] sample_states                # m and m/s, LVLH: row-major, 6 per sample time
float64 flight_time_s                  # s, t_end_s - t_start_s (T of eq. 15)
float64 delta_v_mps                    # m/s, sum over impulses of ||dv||_1 (eq. 15)
float64 delta_v_max_used_mps           # m/s, largest single impulse ||dv||_2 (eq. 12)
float64 cost_j                         # m/s, eq. 15: delta_v_mps + k_weight * flight_time_s
float64 k_weight                       # (m/s)/s, the k of eq. 15
float64 min_clearance_m                # m, smallest distance to any keep-out surface
bool feasible                          # all flags below hold
bool delta_v_ok                        # eq. 12 holds for every impulse
bool collision_free                    # eq. 13 holds along the whole arc
bool plume_free                        # eq. 14 holds for every burn
