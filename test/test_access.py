"""Access-aware install sites (core/access.py) and the time-aware strut keep-outs of the
scheduler: pure core, no ROS. Structure frame / LVLH, m, s."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from truss_assembly.core.access import AccessOptions, access_report, access_sites
from truss_assembly.core.coordination import Track, path_clearance
from truss_assembly.core.geometry import CapsuleKeepOut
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
    assert [t.strut_id for t in st.tasks] == [t.strut_id for t in ac.tasks]
    assert [t.robot_id for t in st.tasks] == [t.robot_id for t in ac.tasks]
    order = [truss.strut_index(t.strut_id) for t in ac.tasks]
    expect = access_sites(truss, order, AccessOptions(), robots=[t.robot_id for t in ac.tasks])
    for t, k in zip(ac.tasks, order):
        np.testing.assert_allclose(t.site, expect.sites[k])
    for t in st.tasks:
        np.testing.assert_allclose(t.site, truss.strut_sites()[truss.strut_index(t.strut_id)])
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


def _tasks(spec, install_s=50.0, strut_at=None):
    from truss_assembly.core.tasks import Task
    out = []
    for i, (sid, robot, site) in enumerate(spec):
        cap = None if strut_at is None else strut_at(sid)
        out.append(Task(i, sid, robot, np.array(site, float), install_s, strut=cap))
    return out


def test_idle_robots_park_at_their_depots_and_leave_just_in_time():
    from test_coordination import ideal_options, straight_plan

    from truss_assembly.core.inprocess import CellExecutor
    depots = {1: [0.0, -20.0, 0.0], 2: [0.0, 20.0, 0.0], 3: [20.0, 0.0, 0.0]}
    spec = [(1, 1, [0, -4, 0]), (2, 2, [0, 4, 0]), (3, 3, [4, 0, 0]), (4, 2, [0, 6, 3]),
            (5, 3, [6, 0, 3]), (6, 2, [0, 8, 6]), (7, 1, [-4, 0, 0])]
    base = ideal_options(min_separation_m=2.0, turnaround_s=5.0, plume_length_m=0.0)
    held = CellExecutor(base, depots, straight_plan()).run(_tasks(spec))
    assert held.success and all(r.retreat is None for r in held.records)
    opts = ideal_options(min_separation_m=2.0, turnaround_s=5.0, plume_length_m=0.0,
                               park_after_installs=3,
                               park_lead_s=120.0)
    res = CellExecutor(opts, depots, straight_plan()).run(_tasks(spec))
    assert res.success and res.struts_assembled == 7
    recs = res.records
    # robot 1: task 0, next task 6 (6 tasks later): home right after the installation
    assert recs[0].retreat is not None
    assert recs[0].retreat.t_start_s == pytest.approx(recs[0].install_end_s + 5.0)
    np.testing.assert_allclose(res.tracks[1].at(recs[0].retreat.t_end_s), depots[1])
    # and out again no earlier than park_lead_s before its installation can start
    assert recs[6].transfer_start_s >= recs[5].install_end_s - 120.0 - 1e-9
    assert recs[6].transfer_start_s > held.records[6].transfer_start_s
    # robot 2 installs every other task (1, 3, 5): it holds; after its last one it goes home
    assert recs[1].retreat is None and recs[3].retreat is None
    assert recs[5].retreat is not None and recs[6].retreat is not None
    assert res.min_separation_m >= 2.0


def test_struts_installed_after_the_flight_are_not_sent_to_the_planner():
    from test_coordination import ideal_options, straight_plan

    from truss_assembly.core.inprocess import CellExecutor
    depots = {1: [0.0, -20.0, 0.0], 2: [0.0, 20.0, 0.0]}

    def strut_at(sid):
        c = np.array([10.0 * sid, 30.0, 0.0])
        return CapsuleKeepOut(c, c + [0.0, 0.0, 2.0], 0.05, f"strut_{sid}")

    spec = [(1, 1, [10, 28, 0]), (2, 1, [20, 28, 0]), (3, 1, [30, 28, 0]),
            (4, 2, [0, 10, 0])]
    plan = straight_plan()
    opts = ideal_options(min_separation_m=2.0, keep_out_horizon_s=150.0,
                               plume_length_m=0.0)
    res = CellExecutor(opts, depots, plan).run(_tasks(spec, strut_at=strut_at))
    assert res.success
    # robot 2 leaves its depot at t0: only struts installed before t0 + 150 s can be met
    req = [q for q in plan.calls if q.robot_id == 2][0]
    starts = {r.task.strut_id: r.install_start_s for r in res.records}
    sent = {c.label for c in req.struts}
    assert sent == {f"strut_{s}" for s in (1, 2, 3) if starts[s] < req.start_time_s + 150.0}
    assert len(sent) < 3


def test_a_robot_holding_in_the_way_is_sent_home_when_nothing_else_works():
    from test_coordination import ideal_options, straight_plan

    from truss_assembly.core.inprocess import CellExecutor
    depots = {1: [0.0, -20.0, 0.0], 2: [20.0, 0.0, 0.0]}
    # robot 2 installs at the origin and holds there, on robot 1's straight way from
    # y = -10 to y = 10
    spec = [(1, 2, [0.0, 0.0, 0.0]), (2, 1, [0.0, -10.0, 0.0]), (3, 1, [0.0, 10.0, 0.0])]
    base = dict(min_separation_m=2.0, plume_length_m=0.0, max_delays=1)
    failed = CellExecutor(ideal_options(**base), depots, straight_plan()).run(_tasks(spec))
    assert not failed.success and failed.struts_assembled == 2
    res = CellExecutor(ideal_options(**base, clear_way_m=1.0), depots,
                       straight_plan()).run(_tasks(spec))
    assert res.success and res.struts_assembled == 3
    rec = res.records[2]
    assert [ev.robot_id for ev in rec.evacuations] == [2]
    assert any("clear the way" in d for d in rec.decisions)
    np.testing.assert_allclose(res.tracks[2].final_position, depots[2])
    assert res.min_separation_m >= 2.0


def _cone_hits(apex, axis, half_angle, slant, a, b, radius, step=0.02):
    """Independent eq. 14 test: does the exhaust cone (apex, unit axis, half-angle rad,
    slant length m) come within ``radius`` of any segment a-b? Dense sampling."""
    f = np.arange(0.0, 1.0 + 1e-9, step / np.linalg.norm(b - a, axis=1).min())
    pts = (a[:, None] + f[None, :, None] * (b - a)[:, None]).reshape(-1, 3)
    v = pts - apex
    s = v @ axis
    q = np.sqrt(np.maximum((v * v).sum(1) - s * s, 0.0))
    c, si = math.cos(half_angle), math.sin(half_angle)
    inside = (s >= 0) & (s <= slant * c) & (q <= s * math.tan(half_angle))
    mantle = (s >= 0) & (s <= slant * c) & (q * c - s * si < radius)
    return bool(np.any(inside | mantle))


def test_plume_free_directions_agree_with_an_independent_cone_test():
    """_plume_free (ΔV along d, exhaust along -d) against dense sampling, random struts
    around a site: it never calls a direction free that the dense test finds hit (it
    may be stricter by its padding)."""
    from truss_assembly.core.access import _plume_free, _strut_points, fibonacci_directions

    rng = np.random.default_rng(3)
    site = np.zeros(3)
    a = rng.uniform(-6, 6, (12, 3))
    b = a + rng.normal(0, 1, (12, 3)) * 2.0
    ends = np.stack([a, b], axis=1)
    pts, gap = _strut_points(ends)
    dirs = fibonacci_directions(64)
    free = _plume_free(site, dirs, pts.reshape(-1, 3), 0.2618, 8.0, 0.05 + gap)
    hits = np.array([_cone_hits(site, -d, 0.2618, 8.0, a, b, 0.05) for d in dirs])
    assert not np.any(free & hits)
    assert free.any() and (~free).any()          # both kinds occur: the test can fail
    # a strut right behind the robot blocks the burn that pushes it away from it
    behind = np.array([[[-3.0, -1.0, 0.0], [-3.0, 1.0, 0.0]]])
    bp, bg = _strut_points(behind)
    ok = _plume_free(site, np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]]),
                     bp.reshape(-1, 3), 0.2618, 8.0, 0.05 + bg)
    assert ok.tolist() == [False, True, True]


def test_plume_aware_sites_leave_a_plume_free_way_in_and_out(big):
    """With the robots' cone (8 m, 15 deg) the access sites' corridors are plume-free
    (checked by the independent cone test against the struts installed before, and
    the site's own strut excluded on the way in), and fewer sites of the block lack a
    plume-free way in or out than with body-only corridors judged the same way."""
    truss, order, robots, _, body_only = big
    opts = AccessOptions(plume_length_m=8.0, plume_half_angle_rad=0.2618)
    acc = access_sites(truss, order, opts, robots=robots)
    ends = truss.strut_endpoints()
    checked = 0
    for i, k in enumerate(order[:120]):
        if not acc.corridor_width_m[k] >= 0.75 or i == 0:
            continue
        before = np.asarray(order[:i])
        d = acc.corridor_dir[k]
        assert not _cone_hits(acc.sites[k], -d, 0.2618, 8.0, ends[before, 0],
                              ends[before, 1], truss.strut_radius_m), (i, k)
        checked += 1
    assert checked > 60
    judged = access_report(truss, order, body_only.sites, opts, robots=robots)
    assert len(acc.inaccessible(opts, departure=True)) < \
        len(judged.inaccessible(opts, departure=True))
