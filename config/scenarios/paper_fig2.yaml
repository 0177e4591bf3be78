# Paper Fig. 2 / Tables 6-7 (Guo, Song, Chen, Shan, section 5): three robots manoeuvre
# around one static spherical obstacle, avoiding collisions (eq. 13) and plume
# impingement (eq. 14); 200 first + 200 second milestones per robot.
#
# The paper gives neither the orbit nor the geometry, the limits or k. Chosen here (and
# why) so that flight times and Delta V are of Table 6's order (~190-230 s, 0.3-0.8 m/s):
#  * orbit: a = 7100 km, e = 0.05 (perigee altitude ~360 km, apogee ~1080 km: a clearly
#    elliptical LEO, the paper's "arbitrary elliptical orbit"); t0 = 600 s after periapsis.
#  * geometry: robots start ~37-40 m from their goals, on opposite sides of a 6 m
#    obstacle (along-track), so the straight lines are blocked; with a ~220 s flight the
#    burns are ~2 x 38 m / 220 s ~ 0.35 m/s plus the detour: 0.5-0.75 m/s (1-norm).
#  * delta_v_max = 0.5 m/s per impulse (eq. 12): larger than one braking/launch burn, so
#    the paper-size transfers are feasible in two or three impulses.
#  * k = 2e-3 (m/s)/s (eq. 15): the two-burn cost 2d/T and kT balance at T = sqrt(2d/k)
#    ~ 200 s for d = 38 m; T_max = 250 s keeps the search in Table 6's range.
#  * plume: 15 deg half-angle, 8 m long -- the obstacle and the other robots (1 m bodies
#    0.5 m radius) must stay out of it at every burn.
# Robots are planned in order; each later robot treats the earlier robots' plans as moving
# keep-outs and a not-yet-planned robot as a sphere holding at its start.
name: paper_fig2
orbit:
  a_m: 7100000.0
  e: 0.05
  mu: 3.986004418e+14
t0_s: 600.0
planner:                     # overrides of config/cell.yaml planner.ros__parameters.planner
  delta_v_max_mps: 0.5
  plume_half_angle_rad: 0.2618
  plume_length_m: 8.0
  k_weight: 0.002
  dt_s: 1.0
  t_max_s: 250.0
  t_edge_min_s: 10.0
  n_flight_times: 256        # N_s
  n_second: 1                # n_s: 200 first + 200 second milestones
  max_first_milestones: 200
  n_solutions: 100000        # I: keep growing to 200 first milestones, best of all
  milestone_batch: 128       # x_rand per round at most (1, 2, 4, ... then 128): this search
                             # never stops early, so larger late rounds only make the tree a
                             # round staler -- over 40 seeds x 3 robots the same mean J as 32
                             # (+0.0004 +- 0.0036 at dt 2 s, +0.0031 +- 0.0035 at 1 s), 6-16 %
                             # fewer instructions per Table 7 row at dt 1-2 s (seeds 1-3;
                             # README, round eleven)
  time_budget_s: 30.0
  robot_radius_m: 0.5
  safety_margin_m: 0.2
obstacles:
  - {center: [0.0, 0.0, 0.0], radius_m: 6.0}
robots:
  - name: robot_1
    start: [-4.0, -18.0, 0.0, 0.0, 0.0, 0.0]
    goal: [4.0, 18.0, 0.0, 0.0, 0.0, 0.0]
  - name: robot_2
    start: [0.0, -19.0, 4.0, 0.0, 0.0, 0.0]
    goal: [0.0, 19.0, -4.0, 0.0, 0.0, 0.0]
  - name: robot_3
    start: [4.0, -18.0, 0.0, 0.0, 0.0, 0.0]
    goal: [-4.0, 18.0, 0.0, 0.0, 0.0, 0.0]
