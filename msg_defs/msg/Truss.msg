# A truss structure placed in the target's LVLH frame (x radial out, y along-track,
# z orbit normal; metres). Published latched on /truss/model.
std_msgs/Header header                 # frame_id "lvlh"; stamp = sim time of publication
string name                            # truss name from its file, e.g. "paper_case"
uint32[] node_ids                      # node ids (>= 1)
geometry_msgs/Point[] node_positions   # m, LVLH, one per node_ids entry
uint32[] strut_ids                     # strut ids (>= 1)
uint32[] strut_node_a                  # node id of each strut's first end
uint32[] strut_node_b                  # node id of each strut's second end
geometry_msgs/Point[] strut_sites      # m, LVLH: where a robot holds to install each strut
float64 strut_radius_m                 # m, keep-out radius of an installed strut (capsule)
Sve[] sves                             # SVE decomposition
string[] crew_sve_types                # SVE type names ...
uint32[] crew_sizes                    # ... and robots each needs (parallel arrays)
