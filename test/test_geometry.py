"""Keep-out geometry, plume cone and the conservative sampling pad (LVLH, SI)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import (
    KeepOutGrid,
    KeepOuts,
    SphereKeepOut,
    conservative_pad,
    plume_distance,
    plume_hits,
    point_segment_distance,
    relative_accel_bound,
)

ORBIT = Orbit(7.1e6, 0.05)


def _sector_points(apex, axis, alpha, length, n, rng):
    """Dense random points of the spherical sector (for brute-force distances)."""
    u = axis / np.linalg.norm(axis)
    a = np.cross(u, [1.0, 0, 0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(u, [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    r = length * rng.random(n) ** (1 / 3)
    th = np.arccos(1 - rng.random(n) * (1 - np.cos(alpha)))
    ph = 2 * np.pi * rng.random(n)
    d = (np.cos(th)[:, None] * u + np.sin(th)[:, None] * (np.cos(ph)[:, None] * a
                                                          + np.sin(ph)[:, None] * b))
    # include the boundary surfaces exactly: rim rays and cap
    return apex + r[:, None] * d


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_plume_distance_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    apex = rng.normal(size=3) * 3
    axis = rng.normal(size=3)
    alpha = rng.uniform(0.05, 1.2)
    length = rng.uniform(1, 10)
    q = apex + rng.normal(size=(20, 3)) * 8
    d = plume_distance(apex, axis, alpha, length, q)
    cloud = _sector_points(apex, axis, alpha, length, 20000, rng)
    brute = np.linalg.norm(q[:, None, :] - cloud[None], axis=-1).min(axis=1)
    # the exact distance is a lower bound of the sampled one and close to it
    assert np.all(d <= brute + 1e-9)
    assert np.all(brute - d < 0.12 * length + 0.05)


def test_plume_distance_cases():
    apex = np.zeros(3)
    axis = np.array([1.0, 0, 0])
    alpha, L = np.deg2rad(30), 5.0
    pts = np.array([[3.0, 0, 0],      # inside
                    [8.0, 0, 0],      # beyond the cap on the axis
                    [-2.0, 0, 0],     # behind the apex
                    [0.0, 4.0, 0]])   # beside the cone
    d = plume_distance(apex, axis, alpha, L, pts)
    assert d[0] == 0.0
    assert_allclose(d[1], 3.0)
    assert_allclose(d[2], 2.0)
    assert_allclose(d[3], 4.0 * np.sin(np.deg2rad(60)))


def test_plume_hits_sphere_capsule_and_moving_robot():
    ko = KeepOuts.build(spheres=[((5.0, 0, 0), 1.0)])
    # dv along -x -> exhaust along +x -> hits the sphere 4 m away (cone 8 m long)
    assert plume_hits((0, 0, 0), (-0.1, 0, 0), 0.0, ko, 0.26, 8.0)
    assert not plume_hits((0, 0, 0), (0.1, 0, 0), 0.0, ko, 0.26, 8.0)
    assert not plume_hits((0, 0, 0), (-0.1, 0, 0), 0.0, ko, 0.26, 3.0)   # too short
    assert not plume_hits((0, 0, 0), (0, 0, 0), 0.0, ko, 0.26, 8.0)      # no burn
    strut = KeepOuts.build(capsules=[((4.0, -3, 0), (4.0, 3, 0), 0.05)])
    assert plume_hits((0, 0, 0), (-0.1, 0, 0), 0.0, strut, 0.1, 8.0)
    assert not plume_hits((0, 0, 0), (0, -0.1, 0), 0.0, strut, 0.1, 8.0)
    robot = KeepOuts.build(moving=[SphereKeepOut.along([0.0, 10.0], [(20.0, 0, 0), (4.0, 0, 0)],
                                                0.5)])
    assert not plume_hits((0, 0, 0), (-0.1, 0, 0), 0.0, robot, 0.26, 8.0)
    assert plume_hits((0, 0, 0), (-0.1, 0, 0), 10.0, robot, 0.26, 8.0)


def test_capsule_plume_sampling_is_conservative():
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = rng.normal(size=3) * 4, rng.normal(size=3) * 4
        ko = KeepOuts.build(capsules=[(a, b, 0.1)], plume_sample_spacing=0.3)
        apex = rng.normal(size=3) * 3
        dv = rng.normal(size=3)
        hit = plume_hits(apex, dv, 0.0, ko, 0.3, 6.0)
        # fine brute force over the segment
        s = np.linspace(0, 1, 4001)[:, None]
        d = plume_distance(apex, -dv, 0.3, 6.0, a + s * (b - a)).min()
        if d < 0.1:
            assert hit


def test_point_segment_distance_and_clearance():
    p = np.array([[0.0, 1.0, 0.0], [3.0, 0.0, 0.0], [-2.0, 0.0, 0.0]])
    d = point_segment_distance(p, np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]))
    assert_allclose(d[:, 0], [1.0, 2.0, 2.0])
    ko = KeepOuts.build(spheres=[((0, 0, 0), 1.0)], capsules=[((5, 0, 0), (5, 5, 0), 0.5)])
    assert_allclose(ko.clearance([[3.0, 0, 0], [0.5, 0, 0]], 0.0), [1.5, -0.5])


def test_moving_sphere_interpolates_and_holds_ends():
    m = SphereKeepOut.along([10.0, 20.0], [(0, 0, 0), (10, 0, 0)], 1.0)
    c = m.centers_at(np.array([0.0, 10.0, 15.0, 25.0]))
    assert_allclose(c[:, 0], [0, 0, 5, 10])
    assert_allclose(m.max_speed, 1.0)
    with pytest.raises(ValueError):
        SphereKeepOut.along([1.0, 0.0], [(0, 0, 0), (1, 0, 0)], 1.0)


def test_keepout_grid_matches_direct_clearance():
    m = SphereKeepOut.along([0.0, 50.0], [(0, -20, 0), (0, 20, 0)], 1.0)
    ko = KeepOuts.build(spheres=[((5, 5, 5), 2.0)], moving=[m])
    grid = KeepOutGrid(ko, 0.0, 0.5, 100)
    pts = np.random.default_rng(0).normal(size=(101, 3)) * 5
    j = np.arange(101)
    direct = ko.clearance(pts, 0.5 * j)
    # the grid shrinks moving keep-outs by their motion pad v*dt/2 = 0.8*0.25
    via = grid.clearance(pts, j)
    assert np.all(via <= direct + 1e-12)
    assert np.all(via >= direct - 0.2 - 1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_sampling_pad_is_conservative(seed):
    """If every dt-sample of an arc clears a sphere by the pad, a 20x finer check of the
    same arc finds no point inside it."""
    rng = np.random.default_rng(seed)
    dt = float(rng.choice([0.5, 1.0, 2.0, 5.0]))
    x0 = np.concatenate([rng.normal(size=3) * 20, rng.normal(size=3) * 0.4])
    t0 = rng.uniform(0, 5000)
    T = 200.0
    coarse = t0 + np.arange(0, T + 1e-9, dt)
    xs = ORBIT.propagate(x0, t0, coarse)
    speed = np.linalg.norm(xs[:, 3:], axis=1).max()
    rmax = np.linalg.norm(xs[:, :3], axis=1).max()
    pad = conservative_pad(speed, dt, relative_accel_bound(ORBIT.a, ORBIT.e, ORBIT.mu,
                                                           rmax, speed))
    # put a sphere just touching the padded clearance at the arc's closest sample
    c = xs[len(xs) // 2, :3] + rng.normal(size=3) * 3
    d = np.linalg.norm(xs[:, :3] - c, axis=1)
    radius = d.min() - pad
    if radius <= 0:
        return
    fine = t0 + np.arange(0, T + 1e-9, dt / 20)
    xf = ORBIT.propagate(x0, t0, fine)
    assert np.linalg.norm(xf[:, :3] - c, axis=1).min() >= radius - 1e-9


def test_accel_bound_holds_along_arcs():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x0 = np.concatenate([rng.normal(size=3) * 50, rng.normal(size=3) * 0.5])
        t = rng.uniform(0, 6000) + np.linspace(0, 300, 3001)
        xs = ORBIT.propagate(x0, t[0], t)
        acc = np.linalg.norm(np.diff(xs[:, 3:], axis=0), axis=1) / (t[1] - t[0])
        bound = relative_accel_bound(ORBIT.a, ORBIT.e, ORBIT.mu,
                                     np.linalg.norm(xs[:, :3], axis=1).max(),
                                     np.linalg.norm(xs[:, 3:], axis=1).max())
        assert acc.max() <= bound


def test_grid_clearance_cutoff_is_exact_below_it():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(24, 3)) * 5 + [0, 20, 0]
    b = a + rng.normal(size=(24, 3)) * 2
    ko = KeepOuts.build(capsules=[(x, y, 0.05) for x, y in zip(a, b)],
                        spheres=[((0, 0, 0), 3.0)])
    grid = KeepOutGrid(ko, 0.0, 1.0, 10)
    p = rng.normal(size=(2000, 3)) * 12 + [0, 15, 0]
    exact = np.minimum((point_segment_distance(p, a, b) - 0.05).min(axis=1),
                       np.linalg.norm(p, axis=1) - 3.0)
    assert_allclose(grid.clearance(p, 0), exact, atol=1e-9)
    cut = grid.clearance(p, 0, cutoff=1.5)
    below = exact < 1.5
    assert_allclose(cut[below], exact[below], atol=1e-9)
    assert np.all(cut[~below] >= 1.5 - 1e-9) and np.all(cut <= exact + 1e-9)


def test_grid_plume_clearance_matches_all_targets_below_cutoff():
    """KeepOutGrid.plume_clearance (strut groups skipped by their bounding sphere) equals
    the direct minimum over every plume target (plume_clearance of KeepOuts) wherever
    that is below the cutoff, and is >= the cutoff elsewhere."""
    from truss_assembly.core.geometry import plume_clearance

    rng = np.random.default_rng(3)
    struts = [(rng.uniform(-6, 6, 3), rng.uniform(-6, 6, 3), 0.05) for _ in range(20)]
    m = SphereKeepOut.along([0.0, 100.0], [(0, -10, 0), (0, 10, 0)], 0.5)
    ko = KeepOuts.build(spheres=[((0, 0, 8), 2.0)], capsules=struts, moving=[m])
    dt = 1.0
    grid = KeepOutGrid(ko, 0.0, dt, 100)
    B = 400
    apex = rng.uniform(-12, 12, (B, 3))
    dv = rng.normal(size=(B, 3)) * 0.1
    j = rng.integers(0, 101, B)
    cutoff = 1.0
    fast = grid.plume_clearance(apex, dv, j, 0.2618, 8.0, cutoff=cutoff)
    ref = plume_clearance(apex, dv, j * dt, ko, 0.2618, 8.0)
    low = ref < cutoff
    assert 0.2 < low.mean() < 0.95
    assert_allclose(fast[low], ref[low], atol=1e-12)
    assert np.all(fast[~low] >= cutoff - 1e-12)
    assert np.all(fast <= ref + 1e-12)


def test_plume_body_gap_bounds_every_plume_from_the_point():
    """KeepOutGrid.plume_body_gap(p, j) - L bounds the plume clearance of every burn fired
    from p at grid index j (obstacle sphere, moving robot, strut groups), and is the
    exact distance to the nearest sphere-like body when there are no struts."""
    from truss_assembly.core.geometry import plume_clearance

    rng = np.random.default_rng(5)
    struts = [(rng.uniform(-6, 6, 3), rng.uniform(-6, 6, 3), 0.05) for _ in range(20)]
    m = SphereKeepOut.along([0.0, 100.0], [(0, -10, 0), (0, 10, 0)], 0.5)
    ko = KeepOuts.build(spheres=[((0, 0, 8), 2.0)], capsules=struts, moving=[m])
    grid = KeepOutGrid(ko, 0.0, 1.0, 100)
    apex = rng.uniform(-25, 25, (300, 3))
    j = rng.integers(0, 101, 300)
    gap = grid.plume_body_gap(apex, j)
    L, alpha = 8.0, 0.2618
    assert 0.1 < (gap >= L).mean() < 0.9                 # both kinds of points occur
    for _ in range(6):                                   # burns in random directions
        dv = rng.normal(size=(300, 3)) * rng.uniform(0.01, 1.0)
        ref = plume_clearance(apex, dv, j * 1.0, ko, alpha, L)
        assert np.all(ref >= gap - L - 1e-9)
    # spheres only: the distance to the nearest surface, at the body's grid time
    ko2 = KeepOuts.build(spheres=[((0, 0, 8), 2.0)], moving=[m])
    g2 = KeepOutGrid(ko2, 0.0, 1.0, 100)
    want = np.minimum(np.linalg.norm(apex - [0, 0, 8], axis=1) - 2.0,
                      np.linalg.norm(apex - m.centers_at(j * 1.0), axis=1) - 0.5)
    assert_allclose(g2.plume_body_gap(apex, j), want, atol=1e-12)
    assert np.all(KeepOutGrid(KeepOuts(), 0.0, 1.0, 10).plume_body_gap(apex[:3], 0) == np.inf)
