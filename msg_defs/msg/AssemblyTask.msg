# One strut installation in a mission sequence (a row entry of the paper's Table 5).
int8 DIRECTION_CLOCKWISE = 1           # paper's "+" assembly direction
int8 DIRECTION_COUNTER_CLOCKWISE = -1  # paper's "-" assembly direction

uint32 index                           # position in the mission's execution order, from 0
                                       # (a sequence with assembled struts starts at their count)
uint32 strut_id                        # strut to install
string sve_id                          # SVE the strut belongs to in this sequence
uint32 robot_id                        # robot that installs it, numbered from 1
int8 direction                         # DIRECTION_* : assembly direction about the SVE axis
geometry_msgs/Point site               # m, LVLH: where the robot holds while installing
float64 planned_start_s                # s from sequence start (time model of the sequencer)
float64 planned_transfer_s             # s, planned transfer time to the site
float64 planned_duration_s             # s, install time of the strut
