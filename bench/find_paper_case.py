"""Search the octet (FCC) lattice for the paper's case structure (section 5, Fig. 1).

Wanted: 10 nodes, 24 struts of equal length, 7 SVEs = 3 square pyramids + 4 tetrahedra,
rigid with rank 24 = 3n - 6 (isostatic), SVEs with disjoint volumes, connected through
shared struts. Candidates: lattice tetrahedra (one per unit cube) and half-octahedra
(an octahedron split across any of its 3 equatorial squares; two halves of one octahedron
must use the same split). Sets are grown from a pyramid at the origin octahedron, one
strut-sharing SVE at a time, pruned by node/strut/type counts, deduplicated.

Run: ``python bench/find_paper_case.py [--write config/trusses/paper_case.yaml]``.
Among all solutions it prints the count and picks the one whose tetrahedra share no strut
with each other, then the most compact (smallest sum of squared node distances from the
node centroid), ties broken by the canonical order.

Result (exhaustive within the window): with ``--disjoint`` (pyramid volumes may not
overlap) there is NO rigid solution -- 4 sets reach 10 nodes / 24 struts but all have
rank 23 (a flat-square mechanism). Allowing the three pyramids to be halves of one
octahedron across its three different equatorial squares gives 700 rigid sets; the most
symmetric one (no two tetrahedra sharing a strut) is the 2-frequency tetrahedron: one octahedron (described by 3 square pyramids,
one on each equatorial square, sharing its 12 struts) with 4 tetrahedra on alternate
faces -- 10 nodes, 24 struts, rank 24 = 3n - 6, exactly the paper's counts.
"""

from __future__ import annotations

import argparse
import itertools
import math

import numpy as np

R = 3  # window half-size in lattice units


def candidates():
    out = []  # (kind, nodes frozenset, edges frozenset, octa key or None)
    rng = range(-R, R + 1)
    for i, j, k in itertools.product(rng, rng, rng):
        corners = [(i + a, j + b, k + c) for a in (0, 1) for b in (0, 1) for c in (0, 1)
                   if (i + a + j + b + k + c) % 2 == 0]
        out.append(("tetrahedron", frozenset(corners),
                    frozenset(frozenset(e) for e in itertools.combinations(corners, 2)),
                    None))
        if (i + j + k) % 2 == 1:
            c = np.array([i, j, k])
            for ax in range(3):
                others = [a for a in range(3) if a != ax]
                base = []
                for a, s in ((others[0], 1), (others[1], 1), (others[0], -1), (others[1], -1)):
                    v = c.copy()
                    v[a] += s
                    base.append(tuple(int(x) for x in v))
                ring = [frozenset((base[q], base[(q + 1) % 4])) for q in range(4)]
                for s in (1, -1):
                    v = c.copy()
                    v[ax] += s
                    apex = tuple(int(x) for x in v)
                    edges = frozenset(ring + [frozenset((apex, b)) for b in base])
                    out.append(("pyramid", frozenset(base + [apex]), edges, ((i, j, k), ax)))
    return out


def rank(nodes, edges):
    idx = {v: n for n, v in enumerate(sorted(nodes))}
    r = np.zeros((len(edges), 3 * len(nodes)))
    for row, e in enumerate(edges):
        a, b = tuple(e)
        d = np.subtract(a, b)
        r[row, 3 * idx[a]:3 * idx[a] + 3] = d
        r[row, 3 * idx[b]:3 * idx[b] + 3] = -d
    return int(np.linalg.matrix_rank(r))


def search(overlap: bool = True):
    cands = candidates()
    start = [n for n, c in enumerate(cands)
             if c[0] == "pyramid" and c[3] == ((1, 0, 0), 2) and (1, 0, 1) in c[1]][0]
    seen, found = set(), []
    stack = [frozenset([start])]
    while stack:
        s = stack.pop()
        if s in seen:
            continue
        seen.add(s)
        nodes = frozenset().union(*(cands[n][1] for n in s))
        edges = frozenset().union(*(cands[n][2] for n in s))
        npyr = sum(cands[n][0] == "pyramid" for n in s)
        if len(nodes) > 10 or len(edges) > 24 or npyr > 3 or len(s) - npyr > 4:
            continue
        if len(s) == 7:
            if len(nodes) == 10 and len(edges) == 24 and rank(nodes, edges) == 24:
                found.append(s)
            continue
        for n, c in enumerate(cands):
            if n in s or not (c[1] & nodes):
                continue
            if c[0] == "pyramid":
                okay = True
                for m in s:
                    o = cands[m]
                    if (not overlap and o[0] == "pyramid" and o[3][0] == c[3][0]
                            and o[3][1] != c[3][1]):
                        okay = False  # halves of one octahedron split differently
                    if o[0] == "pyramid" and o[1] == c[1]:
                        okay = False
                if not okay:
                    continue
            stack.append(s | {n})
    return cands, found


def to_yaml(cands, sol, strut_length=2.0):
    unit = strut_length / math.sqrt(2.0)
    items = sorted(sol, key=lambda n: (cands[n][0] != "pyramid", sorted(cands[n][1])))
    nodes = sorted(frozenset().union(*(cands[n][1] for n in items)),
                   key=lambda v: (v[2], v[1], v[0]))
    nid = {v: i + 1 for i, v in enumerate(nodes)}
    sid: dict = {}
    sves = []
    for n in items:
        ids = []
        for e in sorted(cands[n][2], key=lambda e: sorted(nid[v] for v in e)):
            if e not in sid:
                sid[e] = len(sid) + 1
            ids.append(sid[e])
        sves.append((cands[n][0], ids))
    lines = ["nodes:"]
    for v in nodes:
        lines.append(f"  {nid[v]}: [{unit * v[0]:.12f}, {unit * v[1]:.12f}, {unit * v[2]:.12f}]")
    lines.append("struts:")
    for e, s in sorted(sid.items(), key=lambda kv: kv[1]):
        a, b = sorted(nid[v] for v in e)
        lines.append(f"  {s}: [{a}, {b}]")
    lines.append("sves:")
    for letter, (typ, ids) in zip("abcdefg", sves):
        lines.append(f"  {letter}: {{type: {typ}, struts: [{', '.join(map(str, ids))}]}}")
    return "\n".join(lines) + "\n"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", help="write the chosen structure's nodes/struts/sves here")
    p.add_argument("--disjoint", dest="overlap", action="store_false",
                   help="forbid pyramids that are differently split halves of one octahedron")
    a = p.parse_args()
    cands, found = search(a.overlap)

    def gyration(s):
        pts = np.array(sorted(frozenset().union(*(cands[n][1] for n in s))), float)
        return float(np.sum((pts - pts.mean(axis=0)) ** 2))

    def tet_pairs(s):  # tetrahedra sharing a strut with each other
        tets = [n for n in s if cands[n][0] == "tetrahedron"]
        return sum(1 for x, y in itertools.combinations(tets, 2) if cands[x][2] & cands[y][2])

    found.sort(key=lambda s: (tet_pairs(s), round(gyration(s), 9),
                              sorted(sorted(cands[n][1]) for n in s)))
    print(f"{len(found)} solutions (up to the fixed start pyramid, overlap={a.overlap}); "
          f"chosen: {tet_pairs(found[0]) if found else 0} tet-tet strut pairs, sum of squared node distances from the centroid "
          f"{gyration(found[0]) if found else 0:.3f} lattice units^2")
    if found:
        text = to_yaml(cands, found[0])
        print(text)
        if a.write:
            with open(a.write) as fh:
                head = [ln for ln in fh.read().splitlines() if ln.startswith("#")
                        or ln.startswith("name") or ln.endswith("_m:") or "_m: " in ln]
            with open(a.write, "w") as fh:
                fh.write("\n".join(head) + "\n" + text)


if __name__ == "__main__":
    main()
