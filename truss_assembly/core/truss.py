"""Truss model: nodes, struts and structural volume elements (SVEs), paper section 2.

A truss is

* **nodes** -- points in the *structure frame* (metres). The structure frame is the frame
  the truss file is written in; the cell places it in the target's LVLH/Hill frame
  (x radial outward, y along-track, z orbit angular momentum). With no placement given
  the two coincide, so every position here can be read as LVLH metres.
* **struts** -- pairs of node ids (the bars a robot installs), ids >= 1;
* **SVEs** -- rigid sub-structures (paper: "structural volume elements") naming their
  struts, with a type from :data:`SVE_TYPES` (``tetrahedron``, ``pyramid`` -- the paper's
  pentahedron, a square pyramid -- and ``octahedron``). How many robots a type needs is a
  cell setting (``crew:`` in ``config/cell.yaml``), not part of the truss.

Files (``config/trusses/*.yaml``)::

    name: paper_case
    nodes:  {1: [x, y, z], ...}          # metres, structure frame
    struts: {1: [node_id, node_id], ...}
    sves:   {a: {type: pyramid, struts: [ids...]}, ...}
    strut_radius_m: 0.05                 # optional, keep-out radius of a strut
    site_standoff_m: 0.75                # optional, robot standoff from a strut midpoint

:func:`load_truss` reads and validates a file; every problem is a
:class:`~truss_assembly.core.errors.UserError` naming the file, the offending id and field.

Derived views: :meth:`Truss.connectivity_matrix` (the strut-level matrix epsilon of eq. 1),
:meth:`Truss.sve_graph` (the SVE-level graph of the paper's Fig. 1b),
:meth:`Truss.strut_sites` (where a robot holds to install each strut),
:meth:`Truss.rigidity_rank` (rank of the rigidity matrix, against 3n - 6).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from truss_assembly.core.errors import UserError

#: SVE types: name -> (number of nodes, number of struts). The graph test is
#: :func:`sve_shape_problem`.
SVE_TYPES: dict[str, tuple[int, int]] = {
    "tetrahedron": (4, 6),
    "pyramid": (5, 8),      # square pyramid = the paper's pentahedron
    "octahedron": (6, 12),
}

_GEOM_TOL = 1e-6  # m, coincidence / coplanarity tolerance (relative to strut length)


@dataclass(frozen=True, eq=False)
class SveGraph:
    """SVE-level graph (paper Fig. 1b).

    ``adjacency[i, j]`` is True when SVEs i and j (indices into ``Truss.sve_ids``) share a
    node (and therefore may follow each other in an assembly that keeps the part
    connected); ``shares_strut[i, j]`` when they share at least one strut. The paper draws
    this as a directed graph: every adjacent pair is a pair of arcs i -> j and j -> i, the
    moves an ant can make; :meth:`arcs` lists them. Symmetric, False on the diagonal.
    """

    sve_ids: tuple[str, ...]
    adjacency: np.ndarray        # (n, n) bool
    shares_strut: np.ndarray     # (n, n) bool
    shared_struts: dict[tuple[int, int], tuple[int, ...]]  # (i<j) -> strut ids

    def arcs(self) -> list[tuple[str, str]]:
        """Directed arcs (i, j) by SVE id, both directions of every adjacent pair."""
        ii, jj = np.nonzero(self.adjacency)
        return [(self.sve_ids[i], self.sve_ids[j]) for i, j in zip(ii, jj)]

    def neighbors(self, sve: int) -> np.ndarray:
        """Indices of the SVEs adjacent to SVE index ``sve``."""
        return np.flatnonzero(self.adjacency[sve])


@dataclass(frozen=True, eq=False)
class Truss:
    """A validated truss (use :func:`load_truss` or :meth:`Truss.from_dict`).

    Arrays are read-only. Indices ("index" = position in these arrays, from 0) are used
    by the solvers; ids are what files, messages and users see.

    Attributes:
        name: truss name.
        node_ids: (N,) int node ids.
        nodes: (N, 3) float node positions, m, structure frame.
        strut_ids: (S,) int strut ids.
        strut_nodes: (S, 2) int node *indices* of each strut's ends.
        sve_ids: SVE ids (strings).
        sve_types: SVE type names, parallel to ``sve_ids``.
        sve_struts: per SVE, an int array of strut *indices*.
        strut_radius_m: m, keep-out radius of an installed strut.
        site_standoff_m: m, distance of a strut's install site from its midpoint.
        source: file (or label) it came from, used in error messages.
    """

    name: str
    node_ids: np.ndarray
    nodes: np.ndarray
    strut_ids: np.ndarray
    strut_nodes: np.ndarray
    sve_ids: tuple[str, ...]
    sve_types: tuple[str, ...]
    sve_struts: tuple[np.ndarray, ...]
    strut_radius_m: float = 0.05
    site_standoff_m: float = 0.75
    source: str = "<truss>"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, data: Any, source: str = "<truss>", validate: bool = True) -> Truss:
        """Build from the file mapping (see module doc); validates unless told not to."""
        src = str(source)
        if not isinstance(data, dict):
            raise UserError(src, "file", "expected a mapping with keys name, nodes, struts, sves")
        for key in ("nodes", "struts", "sves"):
            if key not in data:
                raise UserError(src, key, "missing")
            if not isinstance(data[key], dict) or not data[key]:
                raise UserError(src, key, "expected a non-empty mapping of id -> value")
        name = str(data.get("name", Path(src).stem))

        node_ids, pos = [], []
        for nid, xyz in data["nodes"].items():
            nid = _int_id(src, "nodes", nid)
            arr = _vector(src, f"nodes.{nid}", xyz)
            node_ids.append(nid)
            pos.append(arr)
        node_index = {nid: i for i, nid in enumerate(node_ids)}

        strut_ids, ends = [], []
        for sid, pair in data["struts"].items():
            sid = _int_id(src, "struts", sid)
            f = f"struts.{sid}"
            if not isinstance(pair, (list, tuple)) or len(pair) != 2:
                raise UserError(src, f, f"expected [node_id, node_id], got {pair!r}")
            idx = []
            for n in pair:
                if isinstance(n, bool) or not isinstance(n, int):
                    raise UserError(src, f, f"node ids must be integers, got {n!r}")
                if n not in node_index:
                    raise UserError(src, f, f"unknown node id {n}")
                idx.append(node_index[n])
            strut_ids.append(sid)
            ends.append(idx)
        strut_index = {sid: i for i, sid in enumerate(strut_ids)}

        sve_ids, types, sstruts = [], [], []
        for vid, spec in data["sves"].items():
            vid = str(vid)
            f = f"sves.{vid}"
            if not isinstance(spec, dict):
                raise UserError(src, f, "expected a mapping with keys type, struts")
            typ = spec.get("type")
            if typ not in SVE_TYPES:
                raise UserError(src, f + ".type",
                                f"unknown SVE type {typ!r} (known: {', '.join(SVE_TYPES)})")
            ids = spec.get("struts")
            if not isinstance(ids, (list, tuple)) or not ids:
                raise UserError(src, f + ".struts", "expected a non-empty list of strut ids")
            idx = []
            for s in ids:
                if isinstance(s, bool) or not isinstance(s, int) or s not in strut_index:
                    raise UserError(src, f + ".struts", f"unknown strut id {s!r}")
                if strut_index[s] in idx:
                    raise UserError(src, f + ".struts", f"strut {s} listed twice")
                idx.append(strut_index[s])
            sve_ids.append(vid)
            types.append(typ)
            sstruts.append(_ro(np.array(idx, dtype=np.int64)))

        truss = cls(
            name=name,
            node_ids=_ro(np.array(node_ids, dtype=np.int64)),
            nodes=_ro(np.array(pos, dtype=float).reshape(-1, 3)),
            strut_ids=_ro(np.array(strut_ids, dtype=np.int64)),
            strut_nodes=_ro(np.array(ends, dtype=np.int64).reshape(-1, 2)),
            sve_ids=tuple(sve_ids),
            sve_types=tuple(types),
            sve_struts=tuple(sstruts),
            strut_radius_m=_positive(src, "strut_radius_m", data.get("strut_radius_m", 0.05)),
            site_standoff_m=_positive(src, "site_standoff_m",
                                      data.get("site_standoff_m", 0.75)),
            source=src,
        )
        if validate:
            truss.validate()
        return truss

    def to_dict(self) -> dict:
        """The file mapping (inverse of :meth:`from_dict`)."""
        return {
            "name": self.name,
            "strut_radius_m": float(self.strut_radius_m),
            "site_standoff_m": float(self.site_standoff_m),
            "nodes": {int(i): [float(v) for v in p] for i, p in zip(self.node_ids, self.nodes)},
            "struts": {int(s): [int(self.node_ids[a]), int(self.node_ids[b])]
                       for s, (a, b) in zip(self.strut_ids, self.strut_nodes)},
            "sves": {v: {"type": t, "struts": [int(self.strut_ids[i]) for i in st]}
                     for v, t, st in zip(self.sve_ids, self.sve_types, self.sve_struts)},
        }

    def subset(self, sve_ids, name: str | None = None) -> Truss:
        """The sub-truss made of SVEs ``sve_ids`` (their struts and nodes, ids kept)."""
        d = self.to_dict()
        keep = [str(v) for v in sve_ids]
        sves = {v: d["sves"][v] for v in keep}
        struts = {s: d["struts"][s] for s in sorted({s for v in sves.values()
                                                     for s in v["struts"]})}
        nodes = {n: d["nodes"][n] for n in sorted({n for ab in struts.values() for n in ab})}
        return Truss.from_dict({**d, "name": name or f"{self.name}_sub", "nodes": nodes,
                                "struts": struts, "sves": sves}, source=self.source)

    # ------------------------------------------------------------------ validation
    def validate(self) -> Truss:
        """Check the truss; raise :class:`UserError` naming the id and field; return self.

        Checks: coincident nodes, zero-length and duplicate struts, each SVE's struts
        forming its declared type (graph and geometry), every strut in some SVE, and the
        structure being connected. Rigidity is *reported* (:meth:`rigidity_rank`), not
        required.
        """
        src = self.source
        scale = float(np.max(np.ptp(self.nodes, axis=0))) if len(self.nodes) > 1 else 1.0
        tol = _GEOM_TOL * max(scale, 1.0)
        # coincident nodes (sort by rounded position)
        key = np.round(self.nodes / tol).astype(np.int64)
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        dup = np.flatnonzero(first[inv] != np.arange(len(inv)))
        if dup.size:
            i = int(dup[0])
            raise UserError(src, f"nodes.{self.node_ids[i]}",
                            f"coincides with node {self.node_ids[first[inv[i]]]}")
        a, b = self.strut_nodes[:, 0], self.strut_nodes[:, 1]
        lengths = self.strut_lengths()
        bad = np.flatnonzero((a == b) | (lengths <= tol))
        if bad.size:
            raise UserError(src, f"struts.{self.strut_ids[bad[0]]}", "zero length")
        pair = np.sort(self.strut_nodes, axis=1)
        _, first, inv = np.unique(pair, axis=0, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        dup = np.flatnonzero(first[inv] != np.arange(len(inv)))
        if dup.size:
            i = int(dup[0])
            raise UserError(src, f"struts.{self.strut_ids[i]}",
                            f"duplicate of strut {self.strut_ids[first[inv[i]]]} "
                            f"(same nodes {self.node_ids[pair[i, 0]]}, "
                            f"{self.node_ids[pair[i, 1]]})")
        for vid, typ, st in zip(self.sve_ids, self.sve_types, self.sve_struts):
            problem = sve_shape_problem(typ, self.strut_nodes[st], self.nodes, tol)
            if problem:
                raise UserError(src, f"sves.{vid}.struts", f"do not form a {typ}: {problem}")
        used = np.zeros(len(self.strut_ids), bool)
        for st in self.sve_struts:
            used[st] = True
        if not used.all():
            raise UserError(src, f"struts.{self.strut_ids[np.flatnonzero(~used)[0]]}",
                            "in no SVE")
        comp = _components(len(self.node_ids), self.strut_nodes)
        if comp.max() > 0:
            lonely = self.node_ids[comp != comp[0]]
            raise UserError(src, "struts", "structure is not connected: node(s) "
                            f"{', '.join(map(str, lonely[:8]))}"
                            f"{' ...' if lonely.size > 8 else ''} not reachable from node "
                            f"{self.node_ids[0]}")
        return self

    # ------------------------------------------------------------------ lookups
    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_struts(self) -> int:
        return len(self.strut_ids)

    @property
    def n_sves(self) -> int:
        return len(self.sve_ids)

    def node_index(self, node_id: int) -> int:
        return int(self._index("node", self.node_ids)[int(node_id)])

    def strut_index(self, strut_id: int) -> int:
        return int(self._index("strut", self.strut_ids)[int(strut_id)])

    def sve_index(self, sve_id: str) -> int:
        return self._index("sve", self.sve_ids)[str(sve_id)]

    def _index(self, kind: str, ids) -> dict:
        k = f"index_{kind}"
        if k not in self._cache:
            self._cache[k] = {(int(v) if kind != "sve" else v): i for i, v in enumerate(ids)}
        return self._cache[k]

    # ------------------------------------------------------------------ geometry
    def strut_endpoints(self) -> np.ndarray:
        """(S, 2, 3) end positions of every strut, m, structure frame."""
        return self.nodes[self.strut_nodes]

    def strut_lengths(self) -> np.ndarray:
        """(S,) strut lengths, m."""
        e = self.strut_endpoints()
        return np.linalg.norm(e[:, 1] - e[:, 0], axis=1)

    def strut_midpoints(self) -> np.ndarray:
        """(S, 3) strut midpoints, m, structure frame."""
        return self.strut_endpoints().mean(axis=1)

    def sve_nodes(self, sve: int) -> np.ndarray:
        """Sorted node indices of SVE index ``sve``."""
        return np.unique(self.strut_nodes[self.sve_struts[sve]])

    def sve_centroids(self) -> np.ndarray:
        """(n_sves, 3) centroid of each SVE's nodes, m, structure frame."""
        if "centroids" not in self._cache:
            self._cache["centroids"] = _ro(np.array(
                [self.nodes[self.sve_nodes(j)].mean(axis=0) for j in range(self.n_sves)]
            ).reshape(-1, 3))
        return self._cache["centroids"]

    def strut_sites(self) -> np.ndarray:
        """(S, 3) install site of each strut, m, structure frame.

        The site is where a robot holds while installing the strut: the strut midpoint
        moved ``site_standoff_m`` perpendicular to the strut, away from the mean centroid
        of the SVEs containing it (outside the volume it closes). If that direction is
        degenerate (a strut shared symmetrically by SVEs on both sides) the truss centroid
        is used, and failing that a fixed perpendicular (strut x z-axis, else x-axis).
        """
        if "sites" in self._cache:
            return self._cache["sites"]
        mid = self.strut_midpoints()
        e = self.strut_endpoints()
        axis = e[:, 1] - e[:, 0]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        acc = np.zeros_like(mid)
        cnt = np.zeros(len(mid))
        cen = self.sve_centroids()
        for j, st in enumerate(self.sve_struts):
            acc[st] += cen[j]
            cnt[st] += 1
        ref = acc / np.maximum(cnt, 1)[:, None]
        out = np.empty_like(mid)
        fallbacks = (ref, np.broadcast_to(self.nodes.mean(axis=0), mid.shape))
        done = np.zeros(len(mid), bool)
        for r in fallbacks:
            d = mid - r
            d -= np.sum(d * axis, axis=1, keepdims=True) * axis
            n = np.linalg.norm(d, axis=1)
            ok = (~done) & (n > 1e-6)
            out[ok] = d[ok] / n[ok, None]
            done |= ok
        if not done.all():
            rest = ~done
            d = np.cross(axis[rest], [0.0, 0.0, 1.0])
            small = np.linalg.norm(d, axis=1) < 1e-6
            d[small] = np.cross(axis[rest][small], [1.0, 0.0, 0.0])
            out[rest] = d / np.linalg.norm(d, axis=1, keepdims=True)
        sites = _ro(mid + self.site_standoff_m * out)
        self._cache["sites"] = sites
        return sites

    def with_sites(self, sites) -> Truss:
        """A copy of this truss whose :meth:`strut_sites` are ``sites`` ((S, 3), m,
        structure frame; rows in ``strut_ids`` order) -- e.g. the access-aware sites of one
        installation order (:func:`truss_assembly.core.access.access_sites`). Everything
        else is the same truss."""
        arr = np.array(sites, dtype=float).reshape(-1, 3)
        if arr.shape != (self.n_struts, 3) or not np.isfinite(arr).all():
            raise ValueError(f"with_sites: expected {self.n_struts} finite (x, y, z) sites, "
                             f"got shape {arr.shape}")
        t = replace(self, _cache={})
        t._cache["sites"] = _ro(arr)
        return t

    # ------------------------------------------------------------------ graphs
    def connectivity_matrix(self) -> np.ndarray:
        """The strut-level connectivity matrix epsilon of eq. 1, (S, S) int8.

        ``eps[i, j] = 1`` when struts i and j (indices) share a node, else 0; zero
        diagonal. Row/column order = ``strut_ids`` order ("the assembly process starts from
        the top left corner").
        """
        n = self.n_struts
        inc = np.zeros((n, self.n_nodes), np.int8)
        inc[np.arange(n), self.strut_nodes[:, 0]] = 1
        inc[np.arange(n), self.strut_nodes[:, 1]] = 1
        eps = (inc.astype(np.int32) @ inc.T.astype(np.int32)) > 0
        np.fill_diagonal(eps, False)
        return eps.astype(np.int8)

    def sve_graph(self) -> SveGraph:
        """The SVE-level graph (Fig. 1b): adjacency = shared node, plus shared struts."""
        if "sve_graph" in self._cache:
            return self._cache["sve_graph"]
        n = self.n_sves
        node_members: dict[int, list[int]] = {}
        strut_members: dict[int, list[int]] = {}
        for j in range(n):
            for v in self.sve_nodes(j):
                node_members.setdefault(int(v), []).append(j)
            for s in self.sve_struts[j]:
                strut_members.setdefault(int(s), []).append(j)
        adj = np.zeros((n, n), bool)
        for js in node_members.values():
            if len(js) > 1:
                ix = np.array(js)
                adj[np.ix_(ix, ix)] = True
        np.fill_diagonal(adj, False)
        share = np.zeros((n, n), bool)
        shared: dict[tuple[int, int], list[int]] = {}
        for s, js in strut_members.items():
            for i, j in combinations(sorted(js), 2):
                share[i, j] = share[j, i] = True
                shared.setdefault((i, j), []).append(int(self.strut_ids[s]))
        g = SveGraph(self.sve_ids, _ro(adj), _ro(share),
                     {k: tuple(sorted(v)) for k, v in shared.items()})
        self._cache["sve_graph"] = g
        return g

    # ------------------------------------------------------------------ rigidity
    def rigidity_matrix(self) -> np.ndarray:
        """(S, 3N) rigidity matrix: row k has (p_a - p_b) at node a, (p_b - p_a) at b."""
        s = self.n_struts
        r = np.zeros((s, 3 * self.n_nodes))
        a, b = self.strut_nodes[:, 0], self.strut_nodes[:, 1]
        d = self.nodes[a] - self.nodes[b]
        rows = np.arange(s)
        for k in range(3):
            r[rows, 3 * a + k] = d[:, k]
            r[rows, 3 * b + k] = -d[:, k]
        return r

    def rigidity_rank(self, max_nodes: int = 1500) -> int | None:
        """Rank of the rigidity matrix (SVD); rigid in 3-D iff rank == 3N - 6.

        Returns None for trusses above ``max_nodes`` nodes (dense SVD cost grows as N^3).
        """
        if self.n_nodes > max_nodes:
            return None
        r = self.rigidity_matrix()
        scale = float(np.max(self.strut_lengths()))
        return int(np.linalg.matrix_rank(r / scale))

    def rigidity_report(self, max_nodes: int = 1500) -> dict:
        """``{"rank", "required" (3N-6), "rigid", "struts", "redundant"}`` (None if skipped)."""
        rank = self.rigidity_rank(max_nodes)
        need = 3 * self.n_nodes - 6
        return {"rank": rank, "required": need,
                "rigid": None if rank is None else rank == need,
                "struts": self.n_struts,
                "redundant": None if rank is None else self.n_struts - rank}


# ---------------------------------------------------------------------- helpers
def load_truss(path: str | Path, validate: bool = True) -> Truss:
    """Read and validate a truss YAML file (errors: :class:`UserError` naming the file)."""
    from truss_assembly.core.config import load_yaml

    path = Path(path)
    return Truss.from_dict(load_yaml(path), source=str(path), validate=validate)


def sve_shape_problem(typ: str, ends: np.ndarray, nodes: np.ndarray, tol: float) -> str:
    """Why struts ``ends`` ((k, 2) node indices) do not form an SVE of type ``typ``; "" if ok.

    tetrahedron: 4 nodes, 6 struts, every node pair joined, not coplanar.
    pyramid: 5 nodes, 8 struts, one apex joined to all 4 base nodes, the base a 4-cycle
    (no diagonals), base coplanar and the apex off its plane.
    octahedron: 6 nodes, 12 struts, every node joined to all but one (its opposite).
    """
    n_nodes, n_struts = SVE_TYPES[typ]
    vs = np.unique(ends)
    if len(ends) != n_struts:
        return f"{len(ends)} struts, a {typ} has {n_struts}"
    if len(vs) != n_nodes:
        return f"{len(vs)} nodes, a {typ} has {n_nodes}"
    pos = {int(v): i for i, v in enumerate(vs)}
    adj = np.zeros((n_nodes, n_nodes), bool)
    for a, b in ends:
        adj[pos[int(a)], pos[int(b)]] = adj[pos[int(b)], pos[int(a)]] = True
    deg = adj.sum(axis=1)
    p = nodes[vs]
    if typ == "tetrahedron":
        if not (deg == 3).all():
            return "not every node pair is joined"
        vol = abs(np.linalg.det(p[1:] - p[0])) / 6.0
        if vol <= tol ** 3 or vol < 1e-9 * np.ptp(p, axis=0).max() ** 3:
            return "its nodes are coplanar"
        return ""
    if typ == "pyramid":
        apex = np.flatnonzero(deg == 4)
        if len(apex) != 1 or sorted(deg) != [3, 3, 3, 3, 4]:
            return "expected one apex joined to 4 base nodes forming a 4-cycle"
        base = np.flatnonzero(deg == 3)
        sub = adj[np.ix_(base, base)]
        if not (sub.sum(axis=1) == 2).all():
            return "base is not a 4-cycle"
        q = p[base]
        c = q.mean(axis=0)
        _, sv, vt = np.linalg.svd(q - c)
        normal = vt[2]
        size = np.ptp(p, axis=0).max()
        if sv[2] > 1e-6 * size:
            return "base nodes are not coplanar"
        if abs(np.dot(p[apex[0]] - c, normal)) < 1e-6 * size:
            return "apex lies in the base plane"
        return ""
    if typ == "octahedron":
        if not (deg == 4).all():
            return "every node must be joined to all but its opposite node"
        return ""
    return f"no shape test for type {typ!r}"  # pragma: no cover


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    """Connected-component label (0 = component of node 0) of each of ``n`` nodes."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    if n == 0:
        return np.zeros(0, int)
    m = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, lab = connected_components(m, directed=False)
    # relabel so node 0's component is 0
    return np.where(lab == lab[0], 0, lab + 1)


def _int_id(src: str, section: str, value: Any) -> int:
    if isinstance(value, bool):
        raise UserError(src, f"{section}.{value}", "ids must be integers >= 1")
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise UserError(src, f"{section}.{value}", "ids must be integers >= 1") from None
    if v < 1 or str(v) != str(value).strip():
        raise UserError(src, f"{section}.{value}", "ids must be integers >= 1")
    return v


def _vector(src: str, fieldname: str, value: Any) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 3 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise UserError(src, fieldname, f"expected [x, y, z] in metres, got {value!r}")
    arr = np.array(value, dtype=float)
    if not np.isfinite(arr).all():
        raise UserError(src, fieldname, f"must be finite, got {value!r}")
    return arr


def _positive(src: str, fieldname: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            np.isfinite(value) and value > 0):
        raise UserError(src, fieldname, f"expected a positive number of metres, got {value!r}")
    return float(value)


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
