# The paper's case study (Guo, Song, Chen, Shan, section 5, Fig. 1): 10 nodes, 24 struts
# of equal length (2 m), 7 SVEs = 3 pyramids (pentahedra) + 4 tetrahedra, rigid: rigidity
# rank 24 = 3n - 6 (isostatic). The paper does not give Fig. 1's geometry, so this one was
# found on the octet (FCC) lattice by bench/find_paper_case.py (exhaustive search, see its
# docstring): with pyramids of disjoint volume no rigid 10-node/24-strut set exists (all 4
# candidates have rank 23); the chosen structure is the 2-frequency tetrahedron -- a
# central octahedron, described by 3 square pyramids (one on each of its 3 equatorial
# squares; they share the octahedron's 12 struts and overlap in volume), plus 4 corner
# tetrahedra on alternate faces. Strut ids 1-24 and SVE letters a-g do not reproduce the
# paper's Table 5 numbering (unknowable without the figure).
# Positions: metres, structure frame (= target LVLH unless the cell places it otherwise).
name: paper_case
strut_radius_m: 0.05
site_standoff_m: 0.75
nodes:
  1: [0.000000000000, -1.414213562373, -1.414213562373]
  2: [1.414213562373, 0.000000000000, -1.414213562373]
  3: [2.828427124746, 1.414213562373, -1.414213562373]
  4: [1.414213562373, -1.414213562373, 0.000000000000]
  5: [0.000000000000, 0.000000000000, 0.000000000000]
  6: [2.828427124746, 0.000000000000, 0.000000000000]
  7: [1.414213562373, 1.414213562373, 0.000000000000]
  8: [2.828427124746, -1.414213562373, 1.414213562373]
  9: [1.414213562373, 0.000000000000, 1.414213562373]
  10: [0.000000000000, 1.414213562373, 1.414213562373]
struts:
  1: [2, 4]
  2: [2, 5]
  3: [2, 7]
  4: [4, 5]
  5: [4, 9]
  6: [5, 7]
  7: [5, 9]
  8: [7, 9]
  9: [2, 6]
  10: [4, 6]
  11: [6, 9]
  12: [6, 7]
  13: [1, 2]
  14: [1, 4]
  15: [1, 5]
  16: [5, 10]
  17: [7, 10]
  18: [9, 10]
  19: [4, 8]
  20: [6, 8]
  21: [8, 9]
  22: [2, 3]
  23: [3, 6]
  24: [3, 7]
sves:
  a: {type: pyramid, struts: [1, 2, 3, 4, 5, 6, 7, 8]}
  b: {type: pyramid, struts: [1, 2, 9, 4, 10, 5, 7, 11]}
  c: {type: pyramid, struts: [4, 10, 5, 6, 7, 12, 11, 8]}
  d: {type: tetrahedron, struts: [13, 14, 15, 1, 2, 4]}
  e: {type: tetrahedron, struts: [6, 7, 16, 8, 17, 18]}
  f: {type: tetrahedron, struts: [10, 19, 5, 20, 11, 21]}
  g: {type: tetrahedron, struts: [22, 9, 3, 23, 24, 12]}
