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


# ---------------------------------------------------------------------- random blocks
def _lattice_tetrahedron(cube: tuple[int, int, int]) -> tuple[str, tuple]:
    """The tetrahedron of the unit cube with corner ``cube`` (its 4 even-parity corners)."""
    i, j, k = cube
    return "tetrahedron", tuple(sorted((i + a, j + b, k + c) for a in (0, 1) for b in (0, 1)
                                       for c in (0, 1) if (i + a + j + b + k + c) % 2 == 0))


def _lattice_pyramid(centre: tuple[int, int, int], axis: int, sign: int) -> tuple[str, tuple]:
    """The half of the octahedron at odd-parity ``centre`` with apex ``centre + sign *
    e_axis`` (base: the equatorial square normal to ``axis``). Nodes: base ring in
    cyclic order, then the apex."""
    others = [a for a in range(3) if a != axis]
    base = []
    for a, s in ((others[0], 1), (others[1], 1), (others[0], -1), (others[1], -1)):
        v = list(centre)
        v[a] += s
        base.append(tuple(v))
    apex = list(centre)
    apex[axis] += sign
    return "pyramid", tuple(base) + (tuple(apex),)


def _lattice_edges(sve: tuple[str, tuple]) -> frozenset:
    typ, nodes = sve
    if typ == "tetrahedron":
        return frozenset(frozenset(p) for p in
                         ((nodes[a], nodes[b]) for a in range(4) for b in range(a + 1, 4)))
    base, apex = nodes[:4], nodes[4]
    return frozenset([frozenset((base[q], base[(q + 1) % 4])) for q in range(4)]
                     + [frozenset((apex, b)) for b in base])


def _lattice_sves_at(node: tuple[int, int, int]) -> list[tuple[str, tuple]]:
    """Every lattice SVE with ``node`` (an even-parity lattice point) as a vertex: the
    tetrahedra of the 8 unit cubes at it, and the 6 pyramids (3 splits x 2 halves) of each
    of the 6 octahedra it is a vertex of (centres ``node +- e_axis``)."""
    out = [_lattice_tetrahedron((node[0] - a, node[1] - b, node[2] - c))
           for a in (0, 1) for b in (0, 1) for c in (0, 1)]
    for axis in range(3):
        for step in (1, -1):
            centre = list(node)
            centre[axis] += step
            out += [_lattice_pyramid(tuple(centre), split, sign)
                    for split in range(3) for sign in (1, -1)]
    return out


def random_octet_truss(rng, n_sves: int, strut_length_m: float = 2.0,
                       site_standoff_m: float = 1.5, strut_radius_m: float = 0.05,
                       name: str = "random_octet", max_attempts: int = 1000) -> Truss:
    """A random *rigid* truss of ``n_sves`` SVEs on the octet (FCC) lattice, grown like
    the paper case (tetrahedra and square pyramids; a pyramid may be any half of a lattice
    octahedron, split across any of its 3 equatorial squares, as the paper case's 3
    pyramids are).

    Growth: from a random SVE at the origin, add SVEs one at a time (``rng``, an
    ``np.random.Generator``): the candidates are the lattice SVEs that share a strut with
    the part so far, bring at least one new strut, and leave a rigidity deficiency (3n - 6
    minus the rigidity rank) of at most the number of SVEs still to add (a pyramid alone
    is a mechanism: its partner half or a tetrahedron can still brace it); an SVE type is
    drawn uniformly among the candidates' types (a node has 36 lattice pyramids around
    it and 8 tetrahedra), then an SVE of that type. A set that ends not rigid, or a
    growth with no candidate left, starts over, at most ``max_attempts`` times
    (ValueError). Same ``rng`` state, same truss; the result is rigid
    (:meth:`Truss.rigidity_rank` = 3n - 6) and valid.

    Geometry: struts of ``strut_length_m`` (m), node centroid at the origin of the
    structure frame (= LVLH, axes parallel); ``site_standoff_m`` and ``strut_radius_m`` as
    in the truss file (defaults: the paper case's). SVE ids ``a``, ``b``, ... in growth
    order; nodes numbered by lattice (z, y, x); struts in growth order."""
    if not 1 <= n_sves <= 26:
        raise ValueError(f"random_octet_truss: n_sves must be in 1..26, got {n_sves}")
    for _ in range(max_attempts):
        first = _lattice_sves_at((0, 0, 0))
        chosen = [first[int(rng.integers(len(first)))]]
        edges = set(_lattice_edges(chosen[0]))
        while len(chosen) < n_sves:
            nodes = sorted({v for _, vs in chosen for v in vs})
            frontier = sorted({c for v in nodes for c in _lattice_sves_at(v)
                               if c not in chosen and (_lattice_edges(c) & edges)
                               and not _lattice_edges(c) <= edges
                               and all(set(c[1]) != set(o[1]) for o in chosen)})
            steps_left = n_sves - len(chosen) - 1
            frontier = [c for c in frontier
                        if _rigidity_deficiency(edges | _lattice_edges(c)) <= steps_left]
            if not frontier:
                break
            types = sorted({c[0] for c in frontier})     # a type first (see above)
            typ = types[int(rng.integers(len(types)))]
            frontier = [c for c in frontier if c[0] == typ]
            pick = frontier[int(rng.integers(len(frontier)))]
            chosen.append(pick)
            edges |= _lattice_edges(pick)
        if len(chosen) == n_sves and _rigidity_deficiency(edges) == 0:
            return _lattice_to_truss(chosen, strut_length_m, site_standoff_m,
                                     strut_radius_m, name)
    raise ValueError(f"random_octet_truss: no rigid set of {n_sves} SVEs in "
                     f"{max_attempts} attempts")


def _rigidity_deficiency(edges) -> int:
    """3n - 6 minus the rigidity rank of the struts ``edges`` (pairs of lattice points):
    0 = rigid (lattice units; the rank does not depend on the scale)."""
    nodes = sorted({v for e in edges for v in e})
    index = {v: n for n, v in enumerate(nodes)}
    matrix = np.zeros((len(edges), 3 * len(nodes)))
    for row, edge in enumerate(edges):
        a, b = tuple(edge)
        d = np.subtract(a, b)
        matrix[row, 3 * index[a]:3 * index[a] + 3] = d
        matrix[row, 3 * index[b]:3 * index[b] + 3] = -d
    return 3 * len(nodes) - 6 - int(np.linalg.matrix_rank(matrix))


def _lattice_to_truss(chosen, strut_length_m: float, site_standoff_m: float,
                      strut_radius_m: float, name: str) -> Truss:
    """The validated :class:`Truss` of lattice SVEs ``chosen`` (see
    :func:`random_octet_truss` for ids and placement)."""
    lattice_nodes = sorted({v for _, vs in chosen for v in vs}, key=lambda v: (v[2], v[1], v[0]))
    node_id = {v: n + 1 for n, v in enumerate(lattice_nodes)}
    unit = strut_length_m / math.sqrt(2.0)
    centroid = [sum(v[a] for v in lattice_nodes) / len(lattice_nodes) for a in range(3)]
    strut_id: dict = {}
    sves = {}
    for letter, sve in zip("abcdefghijklmnopqrstuvwxyz", chosen):
        ids = []
        for edge in sorted(_lattice_edges(sve), key=lambda e: sorted(node_id[v] for v in e)):
            strut_id.setdefault(edge, len(strut_id) + 1)
            ids.append(strut_id[edge])
        sves[letter] = {"type": sve[0], "struts": ids}
    data = {"name": name, "strut_radius_m": strut_radius_m, "site_standoff_m": site_standoff_m,
            "nodes": {n: [unit * (v[a] - centroid[a]) for a in range(3)]
                      for v, n in node_id.items()},
            "struts": {s: sorted(node_id[v] for v in edge) for edge, s in strut_id.items()},
            "sves": sves}
    return Truss.from_dict(data, source=name)
