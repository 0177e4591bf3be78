"""Access-aware install sites (core/access.py) and the time-aware strut keep-outs of the
scheduler: pure core, no ROS. Structure frame / LVLH, m, s."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from truss_assembly.core.access import AccessOptions, access_report, access_sites
from truss_assembly.core.coordination import CapsuleKeepOut, Track, path_clearance
from truss_assembly.core.lattice import octet_truss
from truss_assembly.core.sequencing import (
    AcoOptions,
    RobotFleet,
    Sequencer,
    SequencerOptions,
)
from truss_assembly.core.truss import load_truss

ROOT = Path(__file__).resolve().parents[1]
BIG = ROOT / "config" / "trusses" / "octet_2x2x2_4m.yaml"


def _point_segment(p, a, b):
    """Independent point-to-segment distances: (P,) points p (P, 3) to segments a-b."""
    d = b - a
    t = np.clip(((p[:, None] - a[None]) * d[None]).sum(-1) / (d * d).sum(-1)[None], 0, 1)
    return np.linalg.norm(p[:, None] - (a[None] + t[..., None] * d[None]), axis=-1)


def _build_order(truss, robots: int):
    """A connectivity-keeping installation order: SVEs by id order (the lattice numbers
    neighbours consecutively), each SVE's new struts in file order, robots round robin."""
    seen, order = set(), []
    for st in truss.sve_struts:
        for s in st.tolist():
            if s not in seen:
                seen.add(s)
                order.append(s)
    return order, [1 + i % robots for i in range(len(order))]


@pytest.fixture(scope="module")
def big():
    truss = load_truss(BIG)
    order, robots = _build_order(truss, 10)
    opts = AccessOptions()
    return truss, order, robots, opts, access_sites(truss, order, opts, robots=robots)


def test_every_strut_of_the_240_strut_block_has_an_accessible_site(big):
    """Each site: >= clearance_m from the axis of every strut installed before it, and a
    straight corridor of half-width >= corridor_m from it to outside the bounding sphere
    of the part -- checked here by sampling the corridor's axis, independently."""
    truss, order, robots, opts, acc = big
    assert truss.n_struts >= 200
    ends = truss.strut_endpoints()
    mids = truss.strut_midpoints()
    assert len(acc.inaccessible(opts)) == 0
    for i, k in enumerate(order):
        site = acc.sites[k]
        axis = ends[k, 1] - ends[k, 0]
        # perpendicular to the strut, standoff from its midpoint
        assert abs(np.dot(site - mids[k], axis)) < 1e-9
        assert np.linalg.norm(site - mids[k]) == pytest.approx(truss.site_standoff_m)
        before = np.array(order[:i], int)
        if i:
            d = _point_segment(site[None], ends[before, 0], ends[before, 1]).min()
            assert d >= opts.clearance_m - 1e-9
            assert d == pytest.approx(acc.clearance_m[k])
        obst = np.append(before, k)
        pts = ends[obst].reshape(-1, 3)
        centre = pts.mean(axis=0)
        radius = np.linalg.norm(pts - centre, axis=1).max()
        u = acc.corridor_dir[k]
        assert np.linalg.norm(u) == pytest.approx(1.0)
        steps = np.arange(0.0, np.linalg.norm(site - centre) + radius + 1.6, 0.02)
        ray = site + steps[:, None] * u
        gap = _point_segment(ray, ends[obst, 0], ends[obst, 1]).min()
        assert gap >= opts.corridor_m - 1e-6
        assert np.linalg.norm(ray[-1] - centre) > radius


def test_static_sites_of_the_block_are_not_all_accessible(big):
    """Why access-aware sites: the fixed sites of inner struts end up behind struts
    installed before them (the cause of the 240-strut run stopping)."""
    truss, order, robots, opts, acc = big
    static = access_report(truss, order, truss.strut_sites(), opts, robots=robots)
    assert len(static.inaccessible(opts)) > 0
    assert len(acc.inaccessible(opts, departure=True)) < \
        len(static.inaccessible(opts, departure=True))


def test_access_sites_are_deterministic_and_respect_installed_struts():
    truss = octet_truss(1, 1, 1, 4.0)
    order, robots = _build_order(truss, 4)
    a = access_sites(truss, order[6:], robots=robots[6:], installed=order[:6])
    b = access_sites(truss, order[6:], robots=robots[6:], installed=order[:6])
    np.testing.assert_array_equal(a.sites, b.sites)
    # the pre-installed struts keep their static sites and count as obstacles
    np.testing.assert_array_equal(a.sites[order[:6]], truss.strut_sites()[order[:6]])
    assert math.isfinite(a.clearance_m[order[6]])
    with pytest.raises(ValueError):
        access_sites(truss, order, robots=robots[:-1])


def test_sequencer_access_sites_are_the_tasks_sites():
    """``Sequencer.solve(sites="access")``: same plan as the static solve, its struts at the
    access-aware sites of its installation order, the time model replayed with them."""
    truss = octet_truss(1, 1, 1, 4.0)
    truss = truss.with_sites(truss.strut_sites())          # a copy: no-op
    c = truss.nodes.mean(axis=0)
    ang = np.linspace(0, 2 * np.pi, 5)[:4]
    fleet = RobotFleet.at(c + 12.0 * np.column_stack([np.cos(ang), np.sin(ang),
                                                       np.zeros(4)]))
    opts = SequencerOptions(aco=AcoOptions(ants=3, iterations=2))
    st = Sequencer(opts).solve(truss, fleet, solver="greedy")
    ac = Sequencer(opts).solve(truss, fleet, solver="greedy", sites="access")
    assert [t.strut for t in st.tasks] == [t.strut for t in ac.tasks]
    assert [t.robot for t in st.tasks] == [t.robot for t in ac.tasks]
    order = [truss.strut_index(t.strut) for t in ac.tasks]
    expect = access_sites(truss, order, AccessOptions(), robots=[t.robot for t in ac.tasks])
    for t, k in zip(ac.tasks, order):
        np.testing.assert_allclose(t.site, expect.sites[k])
    for t in st.tasks:
        np.testing.assert_allclose(t.site, truss.strut_sites()[truss.strut_index(t.strut)])
    assert math.isfinite(ac.assembly_time_s) and ac.assembly_time_s > 0
    with pytest.raises(ValueError, match="site policy"):
        Sequencer(opts).solve(truss, fleet, solver="greedy", sites="nearest")


def test_with_sites_checks_its_input():
    truss = octet_truss(1, 1, 1, 4.0)
    with pytest.raises(ValueError):
        truss.with_sites(np.zeros((3, 3)))
    moved = truss.with_sites(truss.strut_sites() + 1.0)
    np.testing.assert_allclose(moved.strut_sites(), truss.strut_sites() + 1.0)
    np.testing.assert_allclose(truss.strut_sites(), octet_truss(1, 1, 1, 4.0).strut_sites())


def test_a_strut_is_an_obstacle_from_its_installation_on():
    """path_clearance with ``capsules_from_s``: a track crossing a strut's place before the
    strut is installed is clear; after (or holding there later) it is not."""
    strut = CapsuleKeepOut(np.array([0.0, -2.0, 0.0]), np.array([0.0, 2.0, 0.0]), 0.05, "s")
    track = Track(np.array([0.0, 100.0, 200.0]),
                  np.array([[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 0.0, 0.0]]))
    assert path_clearance(track, (), [strut]) < 0                 # always there
    assert path_clearance(track, (), [strut], capsules_from_s=[150.0]) > 4.0
    assert path_clearance(track, (), [strut], capsules_from_s=[50.0]) < 0
    hold = Track.hold(np.array([0.3, 0.0, 0.0]), 0.0)
    # a robot holding next to where a strut will be installed meets it (the hold is open)
    assert path_clearance(hold, (), [strut], capsules_from_s=[1e6]) == pytest.approx(0.25)
