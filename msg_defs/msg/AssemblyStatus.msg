# Progress of the assembly. Published by the coordinator on /assembly/status.
std_msgs/Header header                 # stamp = sim time
uint32 sequence_id                     # MissionSequence being executed
string phase                           # "idle", "executing", "done", "failed"
uint32 struts_total                    # struts in the truss
uint32[] assembled_strut_ids           # in installation order
int32 active_task                      # AssemblyTask.index being installed, -1 when none
uint32 active_strut                    # 0 when none
uint32 active_robot                    # 0 when none
float64 min_separation_m               # m, smallest inter-robot distance so far
float64 min_obstacle_clearance_m       # m, smallest robot-to-keep-out surface distance so far
float64 total_delta_v_mps              # m/s, sum of ||dv||_1 of all robots so far
