"""Truss model: loading, validation errors, rigidity, eps (eq. 1), SVE graph, sites."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from truss_assembly.core.errors import UserError
from truss_assembly.core.lattice import octet_sve_count, octet_truss
from truss_assembly.core.truss import Truss, load_truss

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "trusses" / "paper_case.yaml"


@pytest.fixture(scope="module")
def paper():
    return load_truss(PAPER)


def test_paper_case_counts_and_rigidity(paper):
    assert (paper.n_nodes, paper.n_struts, paper.n_sves) == (10, 24, 7)
    assert sorted(paper.sve_types).count("pyramid") == 3
    assert sorted(paper.sve_types).count("tetrahedron") == 4
    np.testing.assert_allclose(paper.strut_lengths(), 2.0, rtol=1e-9)
    rep = paper.rigidity_report()
    assert rep["rank"] == 24 == rep["required"] and rep["rigid"]


def test_connectivity_matrix_eq1(paper):
    eps = paper.connectivity_matrix()
    assert eps.shape == (24, 24) and (eps == eps.T).all() and not eps.diagonal().any()
    for i in range(24):
        for j in range(24):
            share = bool(set(paper.strut_nodes[i]) & set(paper.strut_nodes[j]))
            assert eps[i, j] == (share and i != j)


def test_sve_graph(paper):
    g = paper.sve_graph()
    n = paper.n_sves
    for i in range(n):
        for j in range(n):
            ni, nj = set(paper.sve_nodes(i)), set(paper.sve_nodes(j))
            si, sj = set(paper.sve_struts[i]), set(paper.sve_struts[j])
            assert g.adjacency[i, j] == (i != j and bool(ni & nj))
            assert g.shares_strut[i, j] == (i != j and bool(si & sj))
    assert len(g.arcs()) == int(g.adjacency.sum())
    # pyramids a, b, c share struts pairwise (halves of one octahedron)
    a, b = paper.sve_index("a"), paper.sve_index("b")
    assert g.shared_struts[(a, b)]


def test_sites_off_the_strut(paper):
    sites = paper.strut_sites()
    mid = paper.strut_midpoints()
    np.testing.assert_allclose(np.linalg.norm(sites - mid, axis=1), paper.site_standoff_m)
    e = paper.strut_endpoints()
    axis = e[:, 1] - e[:, 0]
    np.testing.assert_allclose(np.sum((sites - mid) * axis, axis=1), 0, atol=1e-9)


def test_roundtrip(paper):
    again = Truss.from_dict(paper.to_dict(), source="x")
    np.testing.assert_array_equal(again.nodes, paper.nodes)
    assert again.sve_ids == paper.sve_ids


def _bad(tmp_path, mutate):
    d = yaml.safe_load(PAPER.read_text())
    mutate(d)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(UserError) as ei:
        load_truss(p)
    assert str(p) in str(ei.value)
    return ei.value


def test_unknown_node(tmp_path):
    e = _bad(tmp_path, lambda d: d["struts"].update({3: [2, 99]}))
    assert e.field == "struts.3" and "unknown node id 99" in e.problem


def test_zero_length_strut(tmp_path):
    e = _bad(tmp_path, lambda d: d["struts"].update({3: [2, 2]}))
    assert e.field == "struts.3" and "zero length" in e.problem


def test_duplicate_strut(tmp_path):
    def m(d):
        d["struts"][25] = list(reversed(d["struts"][3]))
    e = _bad(tmp_path, m)
    assert e.field == "struts.25" and "duplicate of strut 3" in e.problem


def test_unknown_strut_in_sve(tmp_path):
    e = _bad(tmp_path, lambda d: d["sves"]["a"]["struts"].__setitem__(0, 77))
    assert e.field == "sves.a.struts" and "unknown strut id 77" in e.problem


def test_sve_wrong_shape(tmp_path):
    def m(d):
        d["sves"]["d"]["type"] = "pyramid"
    e = _bad(tmp_path, m)
    assert e.field == "sves.d.struts" and "do not form a pyramid" in e.problem

    def m2(d):  # a tetrahedron missing one of its struts, replaced by a foreign one
        st = d["sves"]["d"]["struts"]
        other = [s for s in d["struts"] if s not in st][0]
        st[0] = other
    e = _bad(tmp_path, m2)
    assert e.field == "sves.d.struts" and "tetrahedron" in e.problem


def test_unknown_type(tmp_path):
    e = _bad(tmp_path, lambda d: d["sves"]["a"].update(type="cube"))
    assert e.field == "sves.a.type"


def test_strut_in_no_sve(tmp_path):
    def m(d):
        d["nodes"][11] = [9.0, 9.0, 9.0]
        d["struts"][25] = [1, 11]
    e = _bad(tmp_path, m)
    assert e.field == "struts.25" and "in no SVE" in e.problem


def test_not_connected(tmp_path):
    def m(d):
        off = 100.0
        base = max(d["nodes"])
        for k in (1, 2, 3, 4):
            d["nodes"][base + k] = [off + v for v in d["nodes"][k]]
        ids = max(d["struts"])
        pairs = [(1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4)]
        new = []
        for q, (a, b) in enumerate(pairs):
            d["struts"][ids + q + 1] = [base + a, base + b]
            new.append(ids + q + 1)
        d["sves"]["z"] = {"type": "tetrahedron", "struts": new}
    # nodes 1-4 of the paper case need not form a tetrahedron: build a real one instead
    def m_real(d):
        d["nodes"].update({101: [100.0, 0.0, 0.0], 102: [102.0, 0.0, 0.0],
                           103: [101.0, 1.7320508, 0.0], 104: [101.0, 0.5773503, 1.6329932]})
        ids = [201, 202, 203, 204, 205, 206]
        for sid, (a, b) in zip(ids, [(101, 102), (101, 103), (101, 104), (102, 103),
                                     (102, 104), (103, 104)]):
            d["struts"][sid] = [a, b]
        d["sves"]["z"] = {"type": "tetrahedron", "struts": ids}
    e = _bad(tmp_path, m_real)
    assert e.field == "struts" and "not connected" in e.problem


def test_bad_yaml_and_missing(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("nodes: [1, 2\n")
    with pytest.raises(UserError):
        load_truss(p)
    with pytest.raises(UserError):
        load_truss(tmp_path / "missing.yaml")
    p.write_text("nodes: {1: [0, 0]}\nstruts: {1: [1, 1]}\nsves: {a: {type: x, struts: [1]}}")
    with pytest.raises(UserError) as ei:
        load_truss(p)
    assert ei.value.field == "nodes.1"


@pytest.mark.parametrize("cells", [(1, 1, 1), (1, 1, 3), (2, 2, 1)])
def test_octet_lattice(cells):
    t = octet_truss(*cells)
    assert t.n_sves == octet_sve_count(*cells)
    np.testing.assert_allclose(t.strut_lengths(), 2.0, rtol=1e-12)
    assert t.rigidity_report()["rigid"]


def test_octet_reaches_1000_sves():
    t = octet_truss(1, 1, 100, validate=True)
    assert t.n_sves >= 1000
    assert sorted(set(t.sve_types)) == ["pyramid", "tetrahedron"]


def test_subset(paper):
    s = paper.subset(["d", "e"])
    union = set(paper.sve_struts[paper.sve_index("d")]) | set(
        paper.sve_struts[paper.sve_index("e")])
    assert s.n_sves == 2 and s.n_struts == len(union)
