# A mission sequence from the sequencer (paper section 3, Table 5). Latched on
# /assembly/sequence; every replan publishes a new one with a larger sequence_id.
std_msgs/Header header                 # stamp = sim time of publication
uint32 sequence_id                     # 1, 2, ... increments at every (re)plan
string truss_name                      # Truss.name of the truss sequenced
string solver                          # "aco", "exact", "greedy" or "random"
uint32 seed                            # seed of the solver's numpy Generator
string[] sve_order                     # SVE ids in assembly order
AssemblyTask[] tasks                   # strut installations in execution order
uint32[] robot_ids                     # robots the sequence assigns tasks to
uint32[] assembled_strut_ids           # struts already installed before this sequence
float64 assembly_time_s                # s, assembly-time model of the whole sequence (L_k)
uint32 iterations                      # solver iterations run (ACO: N_max)
uint32 best_iteration                  # iteration that found the best sequence
float64 best_cost_s                    # s, best assembly time found (== assembly_time_s)
uint64 evaluations                     # sequences evaluated
float64 runtime_s                      # s of wall time the solver took
