# A campaign (truss-cell campaign SPEC.yaml --out DIR; docs/campaign.md): the paper case
# (config/cell.yaml: its truss, 3 robots, keep-out, planner and coordinator options) run
# in-process for 5 seeds at 8 grid points = 40 missions. SI units.
config: ../cell.yaml                  # relative to this file
mode: cell                            # the config's truss and cell (scenario: random missions)
seeds: {first: 1, count: 5}           # sequencer seed and plan-request base seed 1..5
grid:                                 # cartesian product: 2 x 4 points
  robots.plume_length_m: [4.0, 8.0]   # m, exhaust cone slant length (eq. 14)
  orbit.eccentricity: [0.0, 0.1, 0.2, 0.3]
