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

zenoh_bridge:                                 # node zenoh_bridge (README: Zenoh key expressions)
  ros__parameters:
    enabled: false                            # truss-cell run starts the bridge when true
    zenoh:
      key_prefix: truss                       # keys truss/<cell.name>/...
      mode: peer
      listen: ["tcp/127.0.0.1:7447"]          # loopback only
      connect: [""]                           # peers to connect to ("" = none)
      multicast_scouting: false
      gossip: false
    allow_plan_requests: false                # true: truss/<cell>/robot/<i>/plan forwards to the planner
    plan_timeout_s: 30.0                      # s of wall time for a forwarded plan

markers:                                      # node markers: /visualization/markers for RViz
  ros__parameters:
    markers:
      rate_hz: 2.0                            # Hz of sim time
      robot_radius_m: 0.5                     # m
      plume_half_angle_deg: 15.0              # deg, plume cone drawn at burns
      plume_length_m: 4.0                     # m
      plume_show_s: 5.0                       # s a burn's cone stays visible
      keep_out_centers_m: [.nan]              # flat x,y,z,... (m, LVLH); [.nan] = none
      keep_out_radii_m: [.nan]                # m
