# A robot's state beyond nav_msgs/Odometry. Published on /robot_<i>/state.
uint8 MODE_IDLE = 0                    # at the depot, no task
uint8 MODE_TRANSFERRING = 1            # coasting between impulses of a committed trajectory
uint8 MODE_ASSEMBLING = 2              # holding at a strut site, installing it
uint8 MODE_HOLDING = 3                 # station-keeping (site or depot), waiting

std_msgs/Header header                 # frame_id "lvlh"; stamp = sim time
uint32 robot_id                        # robots numbered from 1
uint8 mode                             # MODE_*
float64[6] state                       # [x y z vx vy vz], m and m/s, LVLH
int32 current_task                     # AssemblyTask.index, -1 when none
uint32 current_strut                   # strut of current_task, 0 when none
float64 delta_v_spent_mps              # m/s, sum of ||dv||_1 of all impulses applied so far
uint32 impulses_applied                # impulses applied so far
