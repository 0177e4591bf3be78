"""The schedule's checks cost a flight's window, not the whole mission (issue 25's scale).

A robot's committed :class:`Track` grows with every transfer (its planner samples), so a
check that interpolates or merges whole tracks costs the mission's length per commit and
the mission's length squared over a mission: at 1,112 struts the tracks hold ~10^5
breakpoints each. These tests pin the answers (bit for bit the same as the whole-track
computation) and that the checks only touch the breakpoints of their window. Frame and
units: LVLH, m, s.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
from test_coordination import ideal_options, straight_plan, tasks_for

import truss_assembly.core.coordination.tracks as tracks_module
from truss_assembly.core.coordination import (
    Track,
    min_separation,
    path_clearance,
)
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.inprocess import CellExecutor

_EPS = 1e-24


def reference_min_separation(a: Track, b: Track, t_from=-math.inf, t_to=math.inf):
    """min_separation as it was before the windowing: every breakpoint of both tracks."""
    grid = np.union1d(a.times, b.times)
    if math.isfinite(t_from):
        grid = np.union1d(grid[grid > t_from], [t_from])
    if math.isfinite(t_to):
        grid = np.union1d(grid[grid < t_to], [t_to])
    d = a.at(grid) - b.at(grid)
    if len(grid) == 1:
        return float(np.linalg.norm(d[0])), float(grid[0])
    d0, d1 = d[:-1], d[1:]
    e = d1 - d0
    ee = np.einsum("ij,ij->i", e, e)
    s = np.clip(-np.einsum("ij,ij->i", d0, e) / np.where(ee > _EPS, ee, 1.0), 0.0, 1.0)
    s = np.where(ee > _EPS, s, 0.0)
    dist = np.linalg.norm(d0 + s[:, None] * e, axis=1)
    i = int(np.argmin(dist))
    return float(dist[i]), float(grid[i] + s[i] * (grid[i + 1] - grid[i]))


def random_track(rng, n: int, t0: float = 0.0) -> Track:
    times = t0 + np.cumsum(rng.uniform(0.1, 5.0, n))
    return Track(times, rng.normal(0.0, 10.0, (n, 3)))


@pytest.mark.parametrize("seed", range(25))
def test_clipped_tracks_give_the_same_answers_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    a, b = random_track(rng, int(rng.integers(1, 60))), random_track(rng, int(rng.integers(1, 60)))
    span = max(a.t_end, b.t_end)
    t_from, t_to = sorted(rng.uniform(-10.0, span + 10.0, 2))
    if seed % 5 == 0:                          # a window edge on a breakpoint
        t_from = min(t_to, float(a.times[len(a.times) // 2]))
    for lo, hi in ((t_from, t_to), (t_from, math.inf), (-math.inf, t_to),
                   (-math.inf, math.inf)):
        assert min_separation(a, b, lo, hi) == reference_min_separation(a, b, lo, hi)
        c = a.clipped(lo, hi)
        t = np.linspace(max(lo, -20.0), min(hi, span + 20.0), 97)
        assert np.array_equal(c.at(t), a.at(t))
    # path clearance from t_from: the positions from then on, as a track of its own
    caps = [CapsuleKeepOut(rng.normal(0, 10, 3), rng.normal(0, 10, 3), 0.3, f"s{k}")
            for k in range(7)]
    sph = [SphereKeepOut("k", 1.0, rng.normal(0, 10, (1, 3)))]
    later = np.concatenate([[t_from], a.times[a.times > t_from]])
    alone = Track(later, a.at(later))
    assert path_clearance(a, sph, caps, t_from) == path_clearance(alone, sph, caps)


class _InterpSpy:
    """numpy for tracks.py with ``interp`` recording how many breakpoints it is given."""

    def __init__(self):
        self.sizes: list[int] = []

    def install(self, monkeypatch):
        spy = types.SimpleNamespace(**{k: getattr(np, k) for k in dir(np)
                                       if not k.startswith("__")})

        def interp(x, xp, fp, *args, **kw):
            self.sizes.append(len(xp))
            return np.interp(x, xp, fp, *args, **kw)

        spy.interp = interp
        monkeypatch.setattr(tracks_module, "np", spy)


def test_window_checks_touch_only_the_window(monkeypatch):
    rng = np.random.default_rng(3)
    long_a = random_track(rng, 100_000)        # a mission's worth of breakpoints
    long_b = random_track(rng, 100_000)
    t_from = long_a.times[-40]
    want = reference_min_separation(long_a, long_b, t_from)
    spy = _InterpSpy()
    spy.install(monkeypatch)
    assert min_separation(long_a, long_b, t_from) == want
    path_clearance(long_a, [], [CapsuleKeepOut([0, 0, 0], [1, 0, 0], 0.1, "s")], t_from)
    long_a.window(t_from, t_from + 50.0)
    in_window = max(int(np.sum(tr.times > t_from)) for tr in (long_a, long_b))
    assert in_window < 1000
    assert spy.sizes and max(spy.sizes) <= in_window + 1, max(spy.sizes)


def test_a_commit_late_in_a_long_mission_checks_its_window_only(monkeypatch):
    """The scheduler's verification (separation, plume, clearance) of a late task: the
    robots' tracks hold every earlier flight's samples, the checks read the new flight's
    window (and the answers -- every commit -- are those of the whole-track checks)."""
    depots = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0], 3: [30.0, 0.0, 0.0]}
    sites = {}
    for k in range(60):                        # 60 installations, 20 per robot
        robot = 1 + k % 3
        sites[100 + k] = (robot, [8.0 * math.cos(k), 8.0 * math.sin(k), 0.5 * (k % 7)])
    tasks = tasks_for(sites, install_s=30.0)
    opts = ideal_options(min_separation_m=2.0, plume_length_m=3.0,
                         park_after_installs=1)
    ex = CellExecutor(opts, depots, straight_plan(100.0, dt=1.0))
    res = ex.run(tasks[:-1])
    assert res.success
    sizes = [len(tr.times) for tr in ex.scheduler.tracks.values()]
    assert min(sizes) > 3000                   # 40 flights of 100 samples per robot
    spy = _InterpSpy()
    spy.install(monkeypatch)
    ex.scheduler.commit_task(tasks[-1])
    assert spy.sizes and max(spy.sizes) < 1000, max(spy.sizes)
