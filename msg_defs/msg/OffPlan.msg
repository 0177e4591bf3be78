# A robot cannot carry on with what it was committed to, and says so for a coordinator to
# act on. On /robot_<i>/off_plan. kind:
#   off_plan        its guidance found it off its committed trajectory (deviation above
#                   the threshold, a correction beyond delta_v_max, or no correction
#                   compliant with the keep-outs and plume constraint before the waypoint):
#                   it flies on uncorrected (or, for the last case, closed loop on its plan);
#                   a coordinator may plan anew from its state
#   off_station     station keeping found no compliant arc at its hold: it drifts
#   install_refused an installation could not start within its wait (the robot was not
#                   within the site tolerance, or another installation ran): not installed
#   install_interrupted  the robot left the site tolerance during an installation: aborted
std_msgs/Header header                 # frame_id "lvlh"; stamp = sim time of the event
uint32 robot_id                        # robots numbered from 1
int32 task_index                       # AssemblyTask.index of the transfer, -1 when none
string kind                            # off_plan, off_station, install_refused, install_interrupted
uint32 strut_id                        # the strut of an installation event, 0 otherwise
float64 deviation_m                    # m: off_plan, the estimated position minus the nominal
                                       # one; install_*, the true distance from the site
string reason                          # why (deviation above threshold, delta-v limit, ...)
float64[6] estimate                    # [x y z vx vy vz], m and m/s, LVLH, the robot's estimate
float64[6] state                       # [x y z vx vy vz], m and m/s, LVLH, true state
