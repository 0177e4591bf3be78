# config/cell_scale_1k.yaml (1,112 struts, 10 robots, 8 m cone, the disassembly solver) with the concurrent strategy
# (issue 25): installations overlap at sites >= coordination.concurrent_separation_m apart
# with no shared node; the sequencer's time model follows it (docs/sequencing.md).
# Against the serial file also: the sequencer prices every move from a site through the
# robot's depot (sequencer.transfers_via_depot: the coordinator parks after each
# installation, so each robot's cycle is two flights).
/**:
  ros__parameters:
    use_sim_time: true
    cell:
      name: scale_10r_octet_5x4x2_4m
      truss_file: trusses/octet_5x4x2_4m.yaml
      num_robots: 10
      truss_origin_m: [-14.142135623730978, -11.313708498984784, -5.6568542494923815]
    orbit: {semi_major_axis_m: 7200000.0, eccentricity: 0.1, mu_m3ps2: 398600441800000.0}
    robots:
      depot_positions_m: [3.786774, 9.739626, 21.576299, -15.35348, -7.575378, 16.781566, 19.934334, -5.803002,
        11.986833, -11.873315, 19.545709, 7.1921, -4.639319, -23.397992, 2.397367, 19.226006, 14.119136,
        -2.397367, -22.735676, 2.469698, -7.1921, 13.705066, -15.59563, -11.986833, 0.353769, 17.116967,
        -16.781566, -7.216504, -7.557912, -21.576299]
      radius_m: 0.5
      safety_margin_m: 0.2
      plume_half_angle_rad: 0.2618
      plume_length_m: 8.0
      delta_v_max_mps: 0.5
    keep_outs:
      centers_m: [0.0, 0.0, -29.97366596101031]
      radii_m: [1.5]
    crew: {tetrahedron: 2, pyramid: 3}
    dispersions: {enabled: false, burn_magnitude_sigma: 0.02, burn_pointing_sigma_rad: 0.0174533, min_impulse_bit_mps: 0.0,
      nav_position_sigma_m: 0.05, nav_velocity_sigma_mps: 0.001, nav_correlation_s: 50.0, seed: 1}
    uncertainty: {k_sigma: 3.0, burn_mps: 0.25}
sequencer:
  ros__parameters:
    aco: {ants: 4, iterations: 5, alpha: 1.0, beta: 0.8, gamma: 0.1, deposit_w: 10.0, evaporation_rho: 0.1,
      initial_pheromone: 1.0, seed: 1, time_beta: 4.0, elitist_weight: 1.0, seed_with_greedy: true, local_search_ants: 2,
      local_search_max_sves: 12, candidates: 3, max_sve_steps: 150000, lower_level_labels: 3, lower_level_max_sves: 12,
      polish_orders: 8, polish_max_sves: 12, tie_break: execution, stagnation_iterations: 0, access_aware: true,
      access_factor: 0.001, access_penalty_s: 100000.0, access_stride: 2}
    exact: {max_sves: 10, max_listed: 1000}
    time: {install_time_s: 60.0, crew_change_s: 30.0, direction_change_s: 10.0, robot_speed_mps: 0.05,
      transfer_overhead_s: 10.0}
    sequencer: {solver: disassembly, transfer_costs: distance, cost_time_budget_s: 0.2, cost_timeout_s: 120.0,
      cost_in_flight: 3, cost_wait_s: 5.0, sites: access, transfers_via_depot: true}
    access: {clearance_m: 1.0, corridor_m: 1.3, n_angles: 24, n_corridor_dirs: 96, candidates: 24, outward_weight: 0.6,
      separation_m: 2.5}
simulator:
  ros__parameters:
    sim:
      rate: 200.0
      tick_s: 20.0
      start_time_s: 0.0
      propagator: stm
      j2: false
      drag: false
      holds: auto
      basilisk:
        inclination_rad: 0.9005899
        raan_rad: 0.0
        arg_periapsis_rad: 0.0
        max_step_s: 5.0
        target_ballistic_coefficient_kgpm2: 100.0
        robot_ballistic_coefficients_kgpm2: [50.0]
        atmosphere_reference_density_kgpm3: 2.0e-12
        atmosphere_reference_altitude_m: 400000.0
        atmosphere_scale_height_m: 60000.0
      paused: false
      lockstep: true
      lockstep_lease_s: 5.0
      site_tolerance_m: 0.5
      install_wait_s: 60.0
      state_file: ''
      resume_delay_s: 2.0
    guidance: {enabled: false, first_check_s: 20.0, correction_interval_s: 60.0, replan_threshold_m: 2.0,
      correction_deadband_m: 0.1, nav_deadband_sigmas: 2.0, velocity_deadband_mps: 0.002, min_time_to_go_s: 30.0,
      retry_interval_s: 10.0, report_blocked_miss_m: 0.5}
    station_keeping: {dead_band_m: 0.25, depot_dead_band_m: 1.0, arc_fraction: 0.7, check_interval_s: 5.0,
      hop_time_s: 100.0, max_coast_s: 150.0}
/**/planner:
  ros__parameters:
    use_sim_time: false
    planner: {plume_margin_m: 0.0, k_weight: 0.002, n_flight_times: 256, n_second: 1, n_neighbors: 12,
      n_solutions: 1, dt_s: 1.0, t_max_s: 400.0, t_edge_min_s: 10.0, max_impulses: 12, max_first_milestones: 200,
      max_iterations: 20000, time_budget_s: 2.0, workspace_margin_m: 20.0, refine: true}
    debug: {answer_delay_s: 0.0}
    request: {max_keep_outs: 64, max_keep_out_samples: 20000, max_struts: 2000, max_position_m: 1000.0,
      max_speed_mps: 10.0, max_flight_time_s: 20000.0, max_start_time_s: 1000000000.0, max_delta_v_mps: 10.0,
      max_time_budget_s: 60.0}
coordinator:
  ros__parameters:
    coordination: {strategy: concurrent, concurrent_separation_m: 4.0, min_separation_m: 2.0, keep_out_pad_m: 0.25,
      plan_time_budget_s: 1.5, plan_time_budget_max_s: 6.0, plan_timeout_s: 10.0, robot_lost_after_s: 30.0,
      replan_timeout_s: 60.0, replan_seeds: 3, delay_step_s: 20.0, max_delays: 6, lead_time_s: 800.0,
      turnaround_s: 20.0, dispatch_margin_s: 400.0, late_replans: 3, keep_out_horizon_s: 450.0, park_after_installs: 1,
      park_lead_s: 400.0, clear_way_m: 4.0, base_seed: 1, completion_grace_s: 120.0, startup_timeout_s: 600.0,
      command_timeout_s: 1.0, clock_gap_s: 1.0, state_file: ''}
zenoh_bridge:
  ros__parameters:
    enabled: false
    zenoh:
      key_prefix: truss
      mode: peer
      listen: ['tcp/127.0.0.1:7447']
      connect: ['']
      multicast_scouting: false
      gossip: false
    allow_plan_requests: false
    plan_timeout_s: 30.0
markers:
  ros__parameters:
    markers: {rate_hz: 5.0, plume_show_s: 5.0}
viewer:
  ros__parameters:
    viewer: {max_frames: 500, burn_show_s: 30.0, nice: 10}
