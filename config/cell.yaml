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
      truss_origin_m: [0.0, 0.0, 0.0]         # m, LVLH position of the truss file's origin
                                              # (structure frame + offset = LVLH, axes parallel)
    orbit:                                    # target orbit (the paper gives none)
      semi_major_axis_m: 7200000.0            # m
      eccentricity: 0.1
      mu_m3ps2: 398600441800000.0             # m^3/s^2, Earth
    robots:
      depot_positions_m: [-8.0, -8.0, 0.0,    # m, LVLH: robot 1's depot (x, y, z), then
                          8.0, -8.0, 0.0,     # robot 2's, robot 3's, ... (3 numbers per
                          0.0, -10.0, 6.0]    # robot, at least cell.num_robots robots)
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

simulator:                                    # the clock source: never uses sim time
  ros__parameters:
    sim:
      rate: 50.0                              # sim seconds per wall second
      tick_s: 1.0                             # s of sim time per step (and per /clock, odom)
      start_time_s: 0.0                       # s since target periapsis at start
      propagator: stm                         # stm (Yamanaka-Ankersen) or nonlinear
      paused: false                           # true: /clock stops (settable at run time)
      site_tolerance_m: 0.5                   # m, an install needs the robot this close to
                                              # its strut's site (0: not checked)
