# The paper's case study (Guo, Song, Chen, Shan, section 5, Fig. 1): 10 nodes, 24 struts
# of equal length (2 m), 7 SVEs = 3 pyramids (pentahedra) + 4 tetrahedra, rigid: rigidity
# rank 24 = 3n - 6 (isostatic). The paper does not give Fig. 1's geometry, so this one was
# found on the octet (FCC) lattice by bench/find_paper_case.py (exhaustive search, see its
# docstring): with pyramids of disjoint volume no rigid 10-node/24-strut set exists (all 4
# candidates have rank 23). Every solution is a central octahedron, described by 3 square
# pyramids (one on each of its 3 equatorial squares; they share the octahedron's 12 struts
# and overlap in volume), plus 4 tetrahedra on 4 of its faces. The one chosen has a strut
# of its own in every SVE (so every SVE installs struts in any order, as in Table 5),
# then the fewest tetrahedron pairs sharing a strut, then the most compact node set.
# Strut ids 1-24 and SVE letters a-g cannot reproduce the paper's Table 5 numbering
# (unknowable without the figure).
# Positions: metres, structure frame (= target LVLH unless the cell places it otherwise).
# Install sites: 1.5 m from each strut's axis (site_standoff_m). A robot body (0.5 m) plus
# the planners' safety margin (0.2 m) plus the strut radius is 0.75 m: a site closer than
# that is inside the keep-out of the strut installed from it. At 1.5 m every site is
# >= 1.18 m from every strut axis (>= 0.43 m clear of the planners' keep-outs) and
# neighbouring sites are >= 1.29 m apart, so far fewer of them are within the cell's 2 m
# robot separation of each other than at 0.75-1.0 m (27 pairs instead of 45-54): fewer
# robots have to make room for the next installation (measured on the paper case: 9 moves
# instead of 20 at 1.0 m; makespan 2600 s instead of 4100 s).
name: paper_case
strut_radius_m: 0.05
site_standoff_m: 1.5        # m, robot centre from the strut axis (see below)
nodes:
  1: [0.000000000000, -1.414213562373, -1.414213562373]
  2: [1.414213562373, 0.000000000000, -1.414213562373]
  3: [1.414213562373, -1.414213562373, 0.000000000000]
  4: [0.000000000000, 0.000000000000, 0.000000000000]
  5: [2.828427124746, 0.000000000000, 0.000000000000]
  6: [1.414213562373, 1.414213562373, 0.000000000000]
  7: [0.000000000000, -1.414213562373, 1.414213562373]
  8: [2.828427124746, -1.414213562373, 1.414213562373]
  9: [1.414213562373, 0.000000000000, 1.414213562373]
  10: [0.000000000000, 1.414213562373, 1.414213562373]
struts:
  1: [2, 3]
  2: [2, 4]
  3: [2, 6]
  4: [3, 4]
  5: [3, 9]
  6: [4, 6]
  7: [4, 9]
  8: [6, 9]
  9: [2, 5]
  10: [3, 5]
  11: [5, 9]
  12: [5, 6]
  13: [1, 2]
  14: [1, 3]
  15: [1, 4]
  16: [3, 7]
  17: [4, 7]
  18: [7, 9]
  19: [4, 10]
  20: [6, 10]
  21: [9, 10]
  22: [3, 8]
  23: [5, 8]
  24: [8, 9]
sves:
  a: {type: pyramid, struts: [1, 2, 3, 4, 5, 6, 7, 8]}
  b: {type: pyramid, struts: [1, 2, 9, 4, 10, 5, 7, 11]}
  c: {type: pyramid, struts: [4, 10, 5, 6, 7, 12, 11, 8]}
  d: {type: tetrahedron, struts: [13, 14, 15, 1, 2, 4]}
  e: {type: tetrahedron, struts: [4, 16, 5, 17, 7, 18]}
  f: {type: tetrahedron, struts: [6, 7, 19, 8, 20, 21]}
  g: {type: tetrahedron, struts: [10, 22, 5, 23, 11, 24]}

