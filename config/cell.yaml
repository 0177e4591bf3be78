# The cell: one file for every node (ROS 2 --params-file form) and for the truss-cell
# command. SI units; positions in the target's LVLH frame (x radial out, y along-track,
# z orbit normal) unless a key says otherwise; times in seconds of simulation time.
/**:
  ros__parameters:
    use_sim_time: true
    cell:
      name: paper_case
      truss_file: trusses/paper_case.yaml     # relative to this file's folder
      num_robots: 3                           # paper section 5: three robots
    crew:                                     # robots an SVE type needs (paper section 5)
      tetrahedron: 2
      pyramid: 3

sequencer:
  ros__parameters:
    aco:                                      # paper section 5 defaults
      ants: 15                                # m
      iterations: 100                         # N_max
      alpha: 1.0                              # a, pheromone exponent
      beta: 0.8                               # b, omega (robot-mission conflict) exponent
      gamma: 0.1                              # c, S (crew change) exponent
      deposit_w: 10.0                         # W
      evaporation_rho: 0.1                    # rho
      initial_pheromone: 1.0                  # sigma_0
      seed: 1
