"""Octet-truss (FCC lattice) generator: beams and platforms with their SVE decomposition.

The octet truss is the face-centred-cubic lattice with every nearest-neighbour pair joined
by a strut; it fills space with regular tetrahedra and octahedra, all struts of one length.
Here each octahedron is split into two square pyramids (the paper's pentahedra) across its
equatorial square normal to z, so the SVE types are ``tetrahedron`` and ``pyramid``.

Coordinates: lattice points are the integer points (i, j, k) with i + j + k even, scaled
by ``strut_length_m / sqrt(2)`` so nearest neighbours are one strut length apart; the
cubic cell edge is ``sqrt(2) * strut_length_m``. A block of ``nx x ny x nz`` cubic cells
spans ``[0, 2 nx] x [0, 2 ny] x [0, 2 nz]`` in lattice units; SVEs whose nodes all lie in the
block are kept (8 tetrahedra and up to 8 pyramids per cell). Positions are metres in the
structure frame (= LVLH unless the cell places the truss elsewhere).

SVE counts: a beam ``1 x 1 x L`` has 10 L SVEs (``L = 100`` -> 1000); a platform
``n x n x 1`` has 8 n^2 + (2n - 1)^2 - ((2n - 1)^2 % 2 ...) -- see :func:`octet_truss`'s
result; use :func:`octet_for_sves` to get a block with about a target number of SVEs.
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.truss import Truss

_UNIT_EDGES_TET = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]


def octet_truss(nx: int, ny: int, nz: int, strut_length_m: float = 2.0,
                name: str | None = None, validate: bool = True) -> Truss:
    """Octet truss block of ``nx x ny x nz`` cubic cells, tetrahedra + square pyramids.

    Node, strut and SVE ids are assigned in a deterministic lexicographic order (nodes by
    (z, y, x), SVEs ``t<n>`` for tetrahedra and ``p<n>`` for pyramids interleaved by
    position so that neighbouring ids are neighbouring SVEs).
    """
    if min(nx, ny, nz) < 1:
        raise ValueError("octet_truss: cell counts must be >= 1")
    if not (strut_length_m > 0 and math.isfinite(strut_length_m)):
        raise ValueError("octet_truss: strut_length_m must be positive")
    X, Y, Z = 2 * nx, 2 * ny, 2 * nz
    polys: list[tuple[tuple[int, int, int], str, list[tuple]]] = []
    # tetrahedra: one per unit cube (its 4 even-parity corners)
    for k in range(Z):
        for j in range(Y):
            for i in range(X):
                corners = [(i + a, j + b, k + c) for c in (0, 1) for b in (0, 1) for a in (0, 1)
                           if (i + a + j + b + k + c) % 2 == 0]
                edges = [(corners[p], corners[q]) for p, q in _UNIT_EDGES_TET]
                polys.append(((2 * k + 1, 2 * j + 1, 2 * i + 1), "tetrahedron", edges))
    # octahedra at odd-parity points with all 6 vertices in the block -> 2 pyramids
    for k in range(1, Z):
        for j in range(1, Y):
            for i in range(1, X):
                if (i + j + k) % 2 == 0:
                    continue
                base = [(i + 1, j, k), (i, j + 1, k), (i - 1, j, k), (i, j - 1, k)]
                ring = [(base[q], base[(q + 1) % 4]) for q in range(4)]
                for dz, tag in ((1, 2), (-1, 0)):
                    apex = (i, j, k + dz)
                    edges = ring + [(apex, b) for b in base]
                    polys.append(((2 * k + tag, 2 * j + 1, 2 * i + 1), "pyramid", edges))
    polys.sort(key=lambda p: p[0])
    node_of: dict[tuple[int, int, int], int] = {}
    strut_of: dict[tuple, int] = {}
    sves = {}
    counts = {"tetrahedron": 0, "pyramid": 0}
    for _, typ, edges in polys:
        ids = []
        for a, b in edges:
            for v in (a, b):
                if v not in node_of:
                    node_of[v] = len(node_of) + 1
            key = (min(a, b), max(a, b))
            if key not in strut_of:
                strut_of[key] = len(strut_of) + 1
            ids.append(strut_of[key])
        counts[typ] += 1
        sid = f"{typ[0]}{counts[typ]}"
        sves[sid] = {"type": typ, "struts": ids}
    unit = strut_length_m / math.sqrt(2.0)
    nodes = {n: [unit * v[0], unit * v[1], unit * v[2]] for v, n in node_of.items()}
    struts = {s: [node_of[a], node_of[b]] for (a, b), s in strut_of.items()}
    data = {"name": name or f"octet_{nx}x{ny}x{nz}", "nodes": nodes, "struts": struts,
            "sves": sves, "site_standoff_m": 0.375 * strut_length_m,
            "strut_radius_m": 0.025 * strut_length_m}
    return Truss.from_dict(data, source=data["name"], validate=validate)


def octet_sve_count(nx: int, ny: int, nz: int) -> int:
    """Number of SVEs :func:`octet_truss` produces for this block (without building it)."""
    tets = 8 * nx * ny * nz
    X, Y, Z = 2 * nx, 2 * ny, 2 * nz
    octs = sum(1 for k in range(1, Z) for j in range(1, Y) for i in range(1, X)
               if (i + j + k) % 2 == 1)
    return tets + 2 * octs


def octet_for_sves(target: int, shape: str = "beam", strut_length_m: float = 2.0,
                   validate: bool = True) -> Truss:
    """A beam (``1 x 1 x L``) or a platform (``n x n x 1``) with >= ``target`` SVEs
    (the smallest such block)."""
    if shape == "beam":
        length = max(1, math.ceil(target / 10))
        return octet_truss(1, 1, length, strut_length_m, validate=validate)
    if shape == "platform":
        n = 1
        while octet_sve_count(n, n, 1) < target:
            n += 1
        return octet_truss(n, n, 1, strut_length_m, validate=validate)
    raise ValueError(f"octet_for_sves: unknown shape {shape!r} (beam or platform)")
