"""The keep-out speed-ups for large trusses give the answers of the straightforward forms.

``KeepOutGrid._capsule_clearance`` (bounds of every strut group at once, only near groups
visited) against the one-group-at-a-time reference, bit for bit, and against the plain
point-segment distance; ``plume_clearance`` against the per-group loop it replaced; the
cached strut samples and strut parts against computing them afresh. Frame: target LVLH
(x radial out, y along-track, z orbit normal); m, m/s.
"""

import numpy as np
import pytest

from truss_assembly.core.geometry import KeepOuts, SphereKeepOut
from truss_assembly.core.geometry import grid as grid_module
from truss_assembly.core.geometry import keepouts as keepouts_module
from truss_assembly.core.geometry.grid import KeepOutGrid
from truss_assembly.core.geometry.plume import plume_distance


def _struts(rng, n, span=20.0):
    """n random struts (0.5-4 m long, some of zero length) in a box of ``span`` m."""
    a = rng.uniform(-span / 2, span / 2, (n, 3))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    length = rng.uniform(0.5, 4.0, n)
    length[rng.random(n) < 0.05] = 0.0
    b = a + direction * length[:, None]
    return a, b, rng.uniform(0.02, 0.3, n)


def _points(rng, n, span=20.0):
    """Points as the planner asks for them: some along short arcs, some anywhere."""
    k = n // 2
    start = rng.uniform(-span / 2, span / 2, (1, 3))
    arc = start + np.cumsum(rng.normal(scale=0.3, size=(k, 3)), axis=0)
    return np.concatenate([arc, rng.uniform(-span / 2 - 3, span / 2 + 3, (n - k, 3))])


def _grid(a, b, r, moving=()):
    return KeepOutGrid(KeepOuts(capsule_a=a, capsule_b=b, capsule_radii=r,
                                moving=tuple(moving)), 0.0, 1.0, 20)


@pytest.mark.parametrize("seed", range(12))
def test_capsule_clearance_is_the_per_group_loop_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    n_struts = [0, 1, 5, 7, 40, 130, 300, 900][seed % 8]
    g = _grid(*_struts(rng, n_struts))
    for n in (1, 3, 64, 700):
        pts = _points(rng, n)
        for cutoff in (0.3, 2.5, 6.0, np.inf):
            got = g._capsule_clearance(pts, cutoff)
            ref = g._capsule_clearance_reference(pts, cutoff)
            assert got.shape == ref.shape == (n,)
            assert np.array_equal(got, ref), (n_struts, n, cutoff)
    states = np.concatenate([_points(rng, 90), rng.normal(size=(90, 3))], axis=1)
    pts = states[:, :3]                                  # strided, as the planner's states
    for cutoff in (2.5, np.inf):
        assert np.array_equal(g._capsule_clearance(pts, cutoff),
                              g._capsule_clearance_reference(pts, cutoff))
    pts = _points(rng, 60).reshape(3, 4, 5, 3)           # any leading shape
    assert np.array_equal(g._capsule_clearance(pts, 2.0),
                          g._capsule_clearance_reference(pts, 2.0))


def test_capsule_clearance_chunks_give_the_same_bits(monkeypatch):
    rng = np.random.default_rng(5)
    g = _grid(*_struts(rng, 200))
    pts = _points(rng, 3000)
    whole = g._capsule_clearance(pts, 3.0)
    monkeypatch.setattr(grid_module, "_BOUND_CHUNK", 97)       # many small chunks
    assert np.array_equal(g._capsule_clearance(pts, 3.0), whole)
    assert np.array_equal(whole, g._capsule_clearance_reference(pts, 3.0))


@pytest.mark.parametrize("seed", range(4))
def test_capsule_clearance_is_the_distance_below_the_cutoff(seed):
    """Against the plain point-segment distance (KeepOuts.clearance): equal (to 1e-9 m,
    the BLAS form's rounding) where below the cutoff, a bound >= the cutoff elsewhere."""
    rng = np.random.default_rng(100 + seed)
    a, b, r = _struts(rng, 150)
    ko = KeepOuts(capsule_a=a, capsule_b=b, capsule_radii=r)
    g = KeepOutGrid(ko, 0.0, 1.0, 20)
    pts = _points(rng, 2000)
    exact = ko.clearance(pts, 0.0)
    cutoff = 1.5
    got = g._capsule_clearance(pts, cutoff)
    below = exact < cutoff - 1e-6
    assert below.sum() > 100 and (~below).sum() > 100
    np.testing.assert_allclose(got[below], exact[below], rtol=0, atol=1e-9)
    assert np.all(got[~below] >= cutoff - 1e-6)
    assert np.all(got <= exact + 1e-9)                   # a lower bound everywhere
    np.testing.assert_allclose(g._capsule_clearance(pts), exact, rtol=0, atol=1e-9)


def _plume_clearance_per_group(g, apex, dv, j, half_angle, length, cutoff):
    """The strut part of KeepOutGrid.plume_clearance as the loop over every strut group
    it was before (every burn live, no bodies)."""
    a, u = apex[:, None, :], -dv[:, None, :]
    lb = (plume_distance(a, u, half_angle, length, g._plume_group_centers[None])
          - g._plume_group_radii)
    best = np.inf
    for k, (points, point_radii, _, _) in enumerate(g._plume_strut_groups):
        near = lb[:, k] < cutoff
        best = np.minimum(best, np.where(near, np.inf, lb[:, k]))
        if np.any(near):
            d = plume_distance(a[near], u[near], half_angle, length, points[None])
            best[near] = np.minimum(best[near], (d - point_radii).min(axis=-1))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_plume_clearance_is_the_per_group_loop_bit_for_bit(seed):
    rng = np.random.default_rng(200 + seed)
    g = _grid(*_struts(rng, [3, 20, 90, 250, 400, 60][seed]))
    for n in (1, 5, 80):
        apex = _points(rng, n)
        dv = rng.normal(scale=0.05, size=(n, 3))
        j = rng.integers(0, 21, n)
        for cutoff in (0.5, 3.0, np.inf):
            got = g.plume_clearance(apex, dv, j, 0.26, 8.0, cutoff=cutoff)
            ref = _plume_clearance_per_group(g, apex, dv, j, 0.26, 8.0, cutoff)
            assert np.array_equal(got, ref), (n, cutoff)


def _samples_afresh(a, b, r, h):
    """KeepOuts' plume samples as computed before the cache: one strut at a time."""
    points, point_radii, owner = [], [], []
    for c, (pa, pb, pr) in enumerate(zip(a, b, r)):
        n = max(2, int(np.ceil(np.linalg.norm(pb - pa) / h)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        points.append(pa + s * (pb - pa))
        point_radii.append(np.full(n, pr + 0.5 * np.linalg.norm(pb - pa) / (n - 1)))
        owner.append(np.full(n, c))
    if not points:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, int)
    return np.concatenate(points), np.concatenate(point_radii), np.concatenate(owner)


@pytest.mark.parametrize("seed", range(4))
def test_cached_strut_samples_are_the_fresh_ones(seed):
    rng = np.random.default_rng(300 + seed)
    a, b, r = _struts(rng, 60)
    for h in (0.25, 0.7):
        for k in (0, 1, 30, 31, 60, 59):          # growing, shrinking, repeated sets
            ko = KeepOuts(capsule_a=a[:k], capsule_b=b[:k], capsule_radii=r[:k],
                          plume_sample_spacing=h)
            pts, rad, own = _samples_afresh(a[:k], b[:k], r[:k], h)
            assert np.array_equal(ko.capsule_samples, pts)
            assert np.array_equal(ko.capsule_sample_radii, rad)
            assert np.array_equal(ko.capsule_sample_owner, own)
            assert ko.capsule_sample_owner.dtype == own.dtype
            assert not ko.capsule_samples.flags.writeable    # shared: read-only
    again = KeepOuts(capsule_a=a, capsule_b=b, capsule_radii=r)
    same = KeepOuts.build(capsules=[(p, q, s) for p, q, s in zip(a, b, r)])
    assert again.capsule_key == same.capsule_key
    assert again.capsule_samples is same.capsule_samples        # one copy per strut set
    moved = b.copy()
    moved[7, 2] += 1e-9                                          # any change: a new key
    assert KeepOuts(capsule_a=a, capsule_b=moved, capsule_radii=r).capsule_key != \
        again.capsule_key


def test_cached_strut_part_is_the_fresh_one(monkeypatch):
    rng = np.random.default_rng(7)
    a, b, r = _struts(rng, 120)
    robot = SphereKeepOut.along([0.0, 30.0], [[0.0, 0.0, 0.0], [3.0, 1.0, 0.0]], 0.9)
    first = _grid(a, b, r)
    cached = _grid(a, b, r, moving=[robot])         # another request, the same struts
    assert cached._strut_groups is first._strut_groups          # (from the cache)
    monkeypatch.setattr(grid_module, "_STRUT_PARTS", keepouts_module._Bounded(8))
    monkeypatch.setattr(keepouts_module, "_STRUT_SET_SAMPLES", keepouts_module._Bounded(8))
    monkeypatch.setattr(keepouts_module, "_ONE_STRUT_SAMPLES", keepouts_module._Bounded(8))
    fresh = _grid(a, b, r, moving=[robot])
    for name in ("_seg_dir", "_seg_len2", "_seg_a_dot_dir", "_seg_a_len2",
                 "_group_centers", "_group_radii", "_plume_group_centers",
                 "_plume_group_radii"):
        assert np.array_equal(getattr(cached, name), getattr(fresh, name)), name
    assert len(cached._strut_groups) == len(fresh._strut_groups) > 10
    owner = fresh.keepouts.capsule_sample_owner
    for (ids, c, rad), (ids2, c2, rad2), (pts, prad, _, _) in zip(
            cached._strut_groups, fresh._strut_groups, fresh._plume_strut_groups):
        assert np.array_equal(ids, ids2) and np.array_equal(c, c2) and rad == rad2
        sel = np.isin(owner, ids)                   # the samples of the group, in order
        assert np.array_equal(pts, fresh.keepouts.capsule_samples[sel])
        assert np.array_equal(prad, fresh.keepouts.capsule_sample_radii[sel])
    pts = _points(rng, 500)
    assert np.array_equal(cached.clearance(pts, 3, cutoff=2.0),
                          fresh.clearance(pts, 3, cutoff=2.0))


@pytest.mark.parametrize("seed", range(3))
def test_capsule_clearance_at_a_cutoff_on_a_bound_and_far_away(seed):
    """Cutoffs equal to a (point, group) bound (the pair is not near: ``<``), ties
    between far bounds, and points hundreds of metres out: still the reference's bits."""
    rng = np.random.default_rng(400 + seed)
    g = _grid(*_struts(rng, 80))
    pts = np.concatenate([_points(rng, 300), rng.uniform(-900, 900, (50, 3)),
                          np.repeat(g._group_centers[:2], 3, axis=0)])     # ties
    d = pts[:, None, :] - g._group_centers
    bounds = np.sqrt(np.einsum("ngi,ngi->ng", d, d)) - g._group_radii
    for cutoff in list(rng.choice(bounds.ravel(), 6)) + [float(bounds.min())]:
        assert np.array_equal(g._capsule_clearance(pts, cutoff),
                              g._capsule_clearance_reference(pts, cutoff))
    bad = pts.copy()
    bad[3, 1] = np.nan                                  # a non-finite point: as before
    assert np.array_equal(g._capsule_clearance(bad, 2.0),
                          g._capsule_clearance_reference(bad, 2.0), equal_nan=True)
