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
                          0.0, -10.0, 6.0]    # robot, at least cell.num_robots robots);
                                              # 8-10 m from the truss (nodes within 3.5 m
                                              # of the origin), >= 10 m apart, clear of
                                              # the keep-out below
      radius_m: 0.5                           # m, body radius (planners, coordinator,
                                              # markers, the run's checks: one value)
      safety_margin_m: 0.2                    # m, the planners keep the body this much
                                              # farther from every keep-out
      plume_half_angle_rad: 0.2618            # rad, eq. 14 exhaust cone half-angle (15 deg)
      plume_length_m: 8.0                     # m, eq. 14 exhaust cone slant length
      delta_v_max_mps: 0.5                    # m/s, eq. 12 per-impulse limit |dv|_2 (planned,
                                              # correction and station-keeping burns)
    keep_outs:                                # static obstacles: spheres (m, LVLH), the
                                              # radius is the body's (KeepOut.msg); used by
                                              # the coordinator (sent to the planners),
                                              # markers and the run's checks
      centers_m: [1.4, -5.5, 0.0]             # x, y, z per sphere ([] = none): a service
                                              # module between the depots and the truss
      radii_m: [1.5]                          # m, one per sphere
    crew:                                     # robots an SVE type needs (paper section 5)
      tetrahedron: 2
      pyramid: 3
    dispersions:                              # what the simulator flies (docs/execution.md):
                                              # all 1 sigma, seeded; here (/**) so every node
                                              # that needs them reads the same values
      enabled: false                          # false: exact burns and navigation (as always)
      burn_magnitude_sigma: 0.02              # fraction of each burn's magnitude (2 %)
      burn_pointing_sigma_rad: 0.0174533      # rad per perpendicular axis (1 deg)
      min_impulse_bit_mps: 0.0                # m/s per LVLH axis, burns quantised (0 = off)
      nav_position_sigma_m: 0.05              # m per axis, estimate = truth + noise
      nav_velocity_sigma_mps: 0.001           # m/s per axis
      nav_correlation_s: 50.0                 # s, correlation time of the navigation error
                                              # (a filter output: first-order Gauss-Markov
                                              # per axis; 50 s = 5 cm / 1 mm/s; 0 = white)
      seed: 1                                 # seed of every burn and navigation draw

    uncertainty:                              # how far a robot may fly off its plan under
                                              # the dispersions (core/uncertainty.py): the
                                              # planners' margin, the robot keep-outs and the
                                              # separation grow by it (0 with dispersions off)
      k_sigma: 3.0                            # standard deviations covered
      burn_mps: 0.25                          # m/s, a planned burn's size for the transfer
                                              # pad (the cell's typical largest burn)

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
      time_beta: 4.0                          # exponent of the time heuristic in eq. 2 (0 = paper)
      elitist_weight: 1.0                     # best-so-far deposit, x W/L_best (0 = paper)
      seed_with_greedy: true                  # greedy solution = initial best-so-far
      local_search_ants: 2                    # best ants of each iteration improved by local
                                              # search (0 = off; 1 left 2 of 10 seeds of a
                                              # random 6-SVE truss at a local optimum)
      local_search_max_sves: 12               # local search only up to this many SVEs
      candidates: 3                           # candidate list: nearest allowed SVEs when more
                                              # than twice as many are allowed (0 = all; the
                                              # paper case's 7 SVEs are never restricted)
      max_sve_steps: 150000                   # cap on ants*iterations*SVEs (large trusses)
      lower_level_labels: 3                   # lower-level beam: partial plans kept per SVE-
                                              # order prefix (1 = greedy per-SVE direction,
                                              # start strut and crew; 2 misjudged the optimal
                                              # orders of 2 of 20 random octet trusses)
      lower_level_max_sves: 12                # beam only up to this many SVEs (else 1)
      polish_orders: 8                        # after the colony: exact lower level for the
                                              # 8 best SVE orders it decoded (0 = off)
      polish_max_sves: 12                     # polish only up to this many SVEs
      tie_break: execution                    # of plans tying the best value, the one the
                                              # execution model predicts fastest (none: the
                                              # solver's own choice)
      stagnation_iterations: 0                # stop after this many iterations without a
                                              # better best-so-far (0 = all N_max, the paper).
                                              # The paper case finds its best by iteration 8
                                              # (40 runs): 25 gives the same answers in ~0.6x
                                              # the time; 100-SVE beams still improve after
                                              # gaps of up to 52 iterations, so the cell keeps 0
      access_aware: false                     # judge plume-free access (access.*, the robots'
                                              # cone) while the ants order, not only after:
                                              # large blocks (the scale configs turn it on)
      access_factor: 0.001                    # eq.-2 factor per site a step leaves without
      access_penalty_s: 100000.0              # s added to an order's value per such site
      access_stride: 2                        # the judge uses every 2nd standoff and
                                              # corridor direction (conservative subset)
    exact:
      max_sves: 10                            # exact solver refuses larger trusses
      max_listed: 1000                        # optimal SVE orders listed at most
    time:                                     # assembly-time model of the sequence (L_k)
      install_time_s: 60.0                    # s per strut (the serial resource); the
                                              # only source: the sequence's tasks carry
                                              # it to the coordinator and simulator
      crew_change_s: 30.0                     # s before an SVE with another crew set
      direction_change_s: 10.0                # s before an SVE with another direction
      robot_speed_mps: 0.05                   # m/s, transfer time estimate = distance/speed
      transfer_overhead_s: 10.0               # s, + this per transfer
    sequencer:
      solver: aco                             # aco, exact, greedy or random
      transfer_costs: distance                # distance (time-model estimate) or planner
                                              # (flight times planned by the robots'
                                              # planners: the two levels coupled, ~12 s
                                              # for the paper case's 624 moves)
      cost_time_budget_s: 0.2                 # s of planner wall time per cost query
      cost_timeout_s: 120.0                   # s of wall time for all cost queries
      cost_in_flight: 3                       # cost queries in flight per planner
      cost_wait_s: 5.0                        # s to wait for the planners to come up (all
                                              # together) before a costing
      sites: static                           # install sites: static (Truss.strut_sites,
                                              # the paper case) or access (chosen along the
                                              # sequence's order: clear, with a corridor
                                              # out; core/access.py; needs distance costs)
      transfers_via_depot: false              # every move from a site priced through the
                                              # robot's depot (a coordinator that parks
                                              # after each installation)
    access:                                   # AccessOptions (sites: access only)
      clearance_m: 1.0                        # m from every installed strut axis (body 0.5 +
                                              # margin 0.2 + strut 0.05 + pad 0.25)
      corridor_m: 1.3                         # m, wanted half-width of a straight corridor
                                              # from the site to open space
      n_angles: 24                            # standoff directions tried per strut
      n_corridor_dirs: 96                     # corridor directions tried
      candidates: 6                           # best directions whose corridors are measured
      outward_weight: 0.6                     # m per unit cosine away from the part
      separation_m: 2.5                       # m from the other robots' latest sites (min
                                              # separation + 2 pads: no evacuation needed)

simulator:                                    # the clock source: never uses sim time
  ros__parameters:
    sim:
      rate: 400.0                             # sim seconds per wall second
      tick_s: 10.0                            # s of sim time per step (and per /clock, odom;
                                              # 40 steps per wall second at rate 400)
      start_time_s: 0.0                       # s since target periapsis at start
      propagator: stm                         # stm (Yamanaka-Ankersen: the planners' model),
                                              # nonlinear (two-body truth) or basilisk
                                              # (Basilisk spacecraft; docs/execution.md)
      j2: false                               # basilisk: Earth's J2 (shipped coefficient)
      drag: false                             # basilisk: differential drag (exponential
                                              # atmosphere; the paper orbit's perigee is at
                                              # 102 km altitude: drag is not meaningful there)
      holds: auto                             # auto (ideal with stm, station keeping with the
                                              # others), ideal (at rest, no propellant) or
                                              # station_keeping (dead band, real burns)
      basilisk:                               # BasiliskOptions
        inclination_rad: 0.9005899            # rad, target orbit plane (51.6 deg; J2 sees it)
        raan_rad: 0.0                         # rad, right ascension of the ascending node
        arg_periapsis_rad: 0.0                # rad, argument of periapsis
        max_step_s: 5.0                       # s, longest RK4 step
        target_ballistic_coefficient_kgpm2: 100.0   # kg/m^2, B = m / (C_D A) of the target
        robot_ballistic_coefficients_kgpm2: [50.0]  # kg/m^2, robot 1, 2, ... (last repeats)
        atmosphere_reference_density_kgpm3: 2.0e-12 # kg/m^3 at the reference altitude
        atmosphere_reference_altitude_m: 400000.0   # m above the equatorial radius
        atmosphere_scale_height_m: 60000.0          # m
      paused: false                           # true: /clock stops (settable at run time)
      lockstep: true                          # sim time stops at the coordinator's clock
                                              # limit while it plans a commit that would
                                              # otherwise come late: the makespan is the
                                              # mission's, not this machine's planning speed
                                              # (false: planning latency at `rate` counts)
      lockstep_lease_s: 5.0                   # s wall, a limit not renewed this long lapses
      site_tolerance_m: 0.5                   # m, an install needs the robot this close to
                                              # its strut's site (0: not checked)
      install_wait_s: 60.0                    # s an install due while the robot is off its
                                              # site (station keeping) waits for it to come
                                              # back, never past its next commitment (0:
                                              # refused at once); then install_refused on
                                              # /robot_<i>/off_plan
      state_file: ""                          # restart state; truss-cell run sets
                                              # OUT/simulator_state.pkl
      resume_delay_s: 2.0                     # s wall time a restored simulator waits
    guidance:                                 # closed-loop flight of transfers (robots'
                                              # on-board guidance; core/guidance.py); burns
                                              # within robots.delta_v_max_mps
      enabled: false                          # false: plans flown open loop (as always)
      first_check_s: 20.0                     # s after each planned burn: first checkpoint
      correction_interval_s: 60.0             # s between later checkpoints
      replan_threshold_m: 2.0                 # m from the committed trajectory: no correction,
                                              # /robot_<i>/off_plan instead
      correction_deadband_m: 0.1              # m, predicted miss at the next waypoint below
                                              # which no correction is made
      nav_deadband_sigmas: 2.0                # nor below 2 sigma of the miss the navigation
                                              # error alone predicts (it grows with the time
                                              # to go)
      velocity_deadband_mps: 0.002            # m/s, velocity error below which the last
                                              # burn gets no correction
      min_time_to_go_s: 30.0                  # s, no correction closer to the next waypoint
      retry_interval_s: 10.0                  # s, a correction the keep-outs or plume cone
                                              # refuse is tried again this much later
      report_blocked_miss_m: 0.5              # m, one still refused at its last try is sent
                                              # to /robot_<i>/off_plan when the predicted
                                              # miss at the waypoint exceeds this
    station_keeping:                          # holds with sim.holds station keeping: hover
                                              # arcs (core/station_keeping.py); burns within
                                              # robots.delta_v_max_mps
      dead_band_m: 0.25                       # m around the hold point at a site: the
                                              # estimate beyond it (and off its arc) re-plans
      depot_dead_band_m: 1.0                  # m, the same for a robot idle at its depot,
                                              # away from the structure (cheaper)
      arc_fraction: 0.7                       # hover arcs stay within 0.7 x the dead band
      check_interval_s: 5.0                   # s between dead-band checks
      hop_time_s: 100.0                       # s, direct return from beyond 1.5 dead bands
                                              # (hover coast times: hop_time_s / 4 and up)
      max_coast_s: 150.0                      # s, longest hover arc

/**/planner:                                  # every robot's planner (namespace /robot_<i>)
  ros__parameters:
    use_sim_time: false                       # a planner never reads a clock (a request
                                              # carries its times): no /clock subscription
    # robot_id: not here -- set per process (-p robot_id:=i; launch does it)
    # orbit.* and robots.* (body, margin, plume cone, delta-v limit): from /**
    planner:                                  # core PlannerOptions (same names and units)
      plume_margin_m: 0.0                     # m, extra gap plume <-> bodies
      k_weight: 0.002                         # (m/s)/s, eq. 15 weight of flight time
      n_flight_times: 256                     # N_s, flight times sampled per neighbour
      n_second: 1                             # n_s, second milestones per first milestone
      n_neighbors: 12                         # n_n, nearest milestones tried as parents
      n_solutions: 1                          # I, solutions collected before stopping
      dt_s: 1.0                               # s, sampling / simulation step
      t_max_s: 400.0                          # s, T_max total flight time
      t_edge_min_s: 10.0                      # s, shortest arc
      max_impulses: 12
      max_first_milestones: 200               # paper section 5: 200 first milestones
      max_iterations: 20000
      time_budget_s: 2.0                      # s of wall time per plan (request may
                                              # override: the coordinator sends 0.5 s)
      workspace_margin_m: 20.0                # m, x_rand box around start/goal
      refine: true                            # LP/SCP refinement toward the lower bound
    debug:
      answer_delay_s: 0.0                     # s wall added per answer (crash tests only)
    request:                                  # sanity limits of a PlanTrajectory request
      max_keep_outs: 64
      max_keep_out_samples: 20000             # centres summed over all keep-outs
      max_struts: 2000
      max_position_m: 1000.0                  # m, |coordinate| of states and keep-outs
      max_speed_mps: 10.0                     # m/s, |velocity component| of states
      max_flight_time_s: 20000.0              # s
      max_start_time_s: 1000000000.0          # s (stamps are int32 seconds)
      max_delta_v_mps: 10.0                   # m/s
      max_time_budget_s: 60.0                 # s

coordinator:
  ros__parameters:
    coordination:                             # the assembly strategy (core/coordination/)
      strategy: serial                        # serial: one installation at a time (the
                                              # paper's); concurrent: installations overlap
                                              # when their sites are far enough apart and
                                              # their struts share no node (beyond the paper)
      concurrent_separation_m: 4.0            # m, sites of overlapping installations
      min_separation_m: 2.0                   # m, smallest robot centre-to-centre distance
      keep_out_pad_m: 0.25                    # m, margin of the robot keep-outs sent to the
                                              # planners (they keep centres >= 2.25 m apart)
      plan_time_budget_s: 0.5                 # s of planner wall time per request
      plan_time_budget_max_s: 2.0             # s, doubled up to this after a budget ran out
      plan_timeout_s: 10.0                    # s of wall time to wait for an answer
      robot_lost_after_s: 30.0                # s wall a planner may stay unreachable before
                                              # its robot is lost: parked, struts replanned
                                              # for the others (0 = never; README)
      replan_timeout_s: 60.0                  # s wall to wait for /assembly/replan
      replan_seeds: 3                         # planner attempts per departure time
      delay_step_s: 20.0                      # s, departure delay step after failures
      max_delays: 6                           # delays tried
      lead_time_s: 300.0                      # s sim time between now and a departure
                                              # (0.75 s wall at rate 400; doubled on retries)
      turnaround_s: 20.0                      # s between an installation end or arrival and
                                              # the robot's next departure
      dispatch_margin_s: 160.0                # s sim time a command precedes its action
                                              # (0.4 s wall at rate 400: a loaded 2-core
                                              # machine took > 0.15 s to deliver one)
      late_replans: 3                         # a command that still reaches the simulator
                                              # too late: stop the robots, plan the struts
                                              # left again from there (this many times per
                                              # mission; 0 = the mission fails)
      keep_out_horizon_s: 450.0               # s of other robots' tracks sent as keep-outs
                                              # (a transfer lasts <= planner t_max_s 400 s);
                                              # also: struts installed later than departure
                                              # + this are not sent (not there yet)
      park_after_installs: 0                  # back to the depot when the next installation
                                              # is >= this many tasks away (0 = hold at the
                                              # site: the paper case)
      park_lead_s: 0.0                        # s, leave the depot no earlier than this before
                                              # the installation can start (0 = when free)
      clear_way_m: 0.0                        # m, after a failed transfer the robots holding
                                              # this close to its way go home, then it is
                                              # planned again (0 = off: the task fails)
      base_seed: 1                            # seed of the first plan request
      completion_grace_s: 120.0               # s sim time after the last planned install
      startup_timeout_s: 20.0                 # s wall time to wait for the cell
      command_timeout_s: 1.0                  # s wall time before a simulator command is
                                              # sent again (README: Reliability)
      clock_gap_s: 1.0                        # s wall without /clock = simulator restarted
      state_file: ""                          # mission state (JSON); truss-cell run sets
                                              # OUT/coordinator_state.json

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
      rate_hz: 5.0                            # Hz of wall time (none while time stands still)
      plume_show_s: 5.0                       # s a burn's cone stays visible
    # robot size, plume cone and keep-outs: robots.* and keep_outs.* of /**

viewer:                                       # node viewer: the live Rerun view (truss-cell
  ros__parameters:                            # run --view; mode, file and ports: set by it)
    viewer:
      max_frames: 500                         # odometry/state/status messages waiting at
                                              # most; beyond, the oldest is dropped (never
                                              # the truss, sequences, trajectories, installs)
      burn_show_s: 30.0                       # s of sim time a burn's arrow and cone stay
      nice: 10                                # lower CPU priority than the cell's nodes
