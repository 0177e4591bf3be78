"""Tests of truss_assembly.core.simulation (LVLH: x radial out, y along-track, z normal; SI)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.simulation import Mode, Simulation, SimulationOptions

ORBIT = Orbit(7.2e6, 0.1)
R0 = np.array([0.0, -40.0, 0.0])
R1 = np.array([12.0, 25.0, -6.0])


def _plan(orbit, r0, r1, t0, dt):
    arc = orbit.two_impulse(r0, np.zeros(3), r1, t0, dt)
    assert not arc.singular
    return [(t0, arc.dv_depart), (t0 + dt, arc.dv_arrive_to(np.zeros(3)))], arc


@pytest.mark.parametrize("ticks", [1, 7, 250])
def test_transfer_stm_lands_and_holds(ticks):
    t0, dt = 500.0, 900.0
    sim = Simulation(ORBIT, t0=100.0)
    sim.add_robot(1, np.r_[R0, 0.3, 0, 0], mode=Mode.HOLDING)   # velocity zeroed by hold
    assert np.all(sim.state(1)[3:] == 0)
    imps, arc = _plan(ORBIT, R0, R1, t0, dt)
    sim.command_transfer(1, imps, t0 + dt, goal_state=np.r_[R1, 0, 0, 0], task_index=4)
    events = []
    for t in np.linspace(100.0, 2000.0, ticks + 1)[1:]:
        events += sim.step_to(t)
        if t < t0:
            np.testing.assert_array_equal(sim.state(1), np.r_[R0, 0, 0, 0])
    kinds = [e.kind for e in events]
    assert kinds == ["departed", "impulse", "impulse", "arrived"]
    arrived = events[-1]
    assert arrived.t_s == t0 + dt and arrived.task_index == 4
    assert arrived.miss_m < 1e-9 * np.linalg.norm(R1)
    assert arrived.residual_mps < 1e-12
    st = sim.status(1)
    assert st.mode == Mode.HOLDING and st.impulses_applied == 2
    expected_dv = np.abs(arc.dv_depart).sum() + np.abs(arc.v_arrive).sum()
    assert st.delta_v_spent_mps == pytest.approx(expected_dv, rel=1e-12)
    np.testing.assert_allclose(st.state, np.r_[R1, 0, 0, 0], atol=1e-9)
    sim.step_to(5000.0)  # holding: no drift
    np.testing.assert_allclose(sim.state(1), np.r_[R1, 0, 0, 0], atol=1e-9)
    assert sim.events == events


def test_midflight_state_matches_stm():
    t0, dt = 0.0, 1200.0
    sim = Simulation(ORBIT)
    sim.add_robot(2, np.r_[R0, 0, 0, 0])
    imps, arc = _plan(ORBIT, R0, R1, t0, dt)
    sim.command_transfer(2, imps, t0 + dt)
    sim.step_to(700.0)
    assert sim.status(2).mode == Mode.TRANSFERRING
    assert np.isnan(sim.status(2).hold_position).all()
    np.testing.assert_allclose(sim.state(2), ORBIT.propagate(np.r_[R0, arc.v_depart], t0, 700.0),
                               rtol=1e-13, atol=1e-12)


def test_nonlinear_propagator_close_to_linear_plan():
    t0, dt = 0.0, 1500.0
    sims = {}
    for prop in ("stm", "nonlinear"):
        sim = Simulation(ORBIT, SimulationOptions(propagator=prop))
        sim.add_robot(1, np.r_[R0, 0, 0, 0])
        imps, _ = _plan(ORBIT, R0, R1, t0, dt)
        sim.command_transfer(1, imps, t0 + dt, goal_state=np.r_[R1, 0, 0, 0])
        ev = []
        for t in np.linspace(0, 2000, 9)[1:]:
            ev += sim.step_to(t)
        sims[prop] = ev[-1]
    nl = sims["nonlinear"]
    assert nl.kind == "arrived"
    # linearization error at ~50 m separation: small but nonzero
    assert 1e-9 < nl.miss_m < 1e-3 * np.linalg.norm(R1 - R0)
    assert nl.residual_mps < 1e-5


def test_nonlinear_step_invariance():
    sims = []
    for ticks in (1, 20):
        sim = Simulation(ORBIT, SimulationOptions(propagator="nonlinear"))
        sim.add_robot(1, [10.0, 0, 0, 0, -0.02, 0.001], mode=Mode.TRANSFERRING)
        for t in np.linspace(0, 3000, ticks + 1)[1:]:
            sim.step_to(t)
        sims.append(sim.state(1))
    np.testing.assert_allclose(sims[0], sims[1], atol=1e-7)


def test_hold_aborts_transfer_and_counts_stop_burn():
    sim = Simulation(ORBIT)
    sim.add_robot(1, np.r_[R0, 0, 0, 0])
    imps, _ = _plan(ORBIT, R0, R1, 0.0, 1000.0)
    sim.command_transfer(1, imps, 1000.0)
    sim.step_to(400.0)
    v = sim.state(1)[3:]
    before = sim.status(1).delta_v_spent_mps
    ev = sim.command_hold(1)
    assert [e.kind for e in ev] == ["aborted", "impulse", "hold"]
    np.testing.assert_allclose(ev[1].dv, -v)
    st = sim.status(1)
    assert st.mode == Mode.HOLDING and np.all(st.state[3:] == 0)
    assert st.delta_v_spent_mps == pytest.approx(before + np.abs(v).sum())
    pos = st.state[:3].copy()
    assert sim.step_to(3000.0) == []          # queued impulse and arrival were cancelled
    np.testing.assert_array_equal(sim.state(1)[:3], pos)


def test_hold_lets_an_installation_in_progress_finish_and_cancels_what_follows():
    """A hold while a robot installs (e.g. sent on a state a few ms old, as a coordinator
    stopping the robots after a crash does) finishes that installation -- it used to
    tear it off, and the strut was installed a second time later -- and cancels the
    actions committed after it; a hold before the installation starts cancels it."""
    sim = Simulation(ORBIT)
    sim.add_robot(1, np.r_[R1, 0, 0, 0])
    sim.command_install(1, strut_id=17, start_time_s=100.0, duration_s=300.0)
    back, _ = _plan(ORBIT, R1, R0, 500.0, 700.0)
    sim.command_transfer(1, back, 1200.0)
    sim.step_to(150.0)
    assert sim.status(1).mode == Mode.ASSEMBLING
    ev = sim.command_hold(1)
    assert [e.kind for e in ev] == ["aborted", "hold"]       # the transfer after it
    assert "strut 17" in ev[-1].message
    with pytest.raises(ValueError, match="busy"):            # still installing
        sim.command_install(1, 3, 200.0, 10.0)
    ev = sim.step_to(2000.0)
    assert [e.kind for e in ev] == ["install_done"] and ev[0].strut_id == 17
    st = sim.status(1)
    assert st.mode == Mode.HOLDING
    np.testing.assert_array_equal(st.state[:3], R1)           # never left the site

    early = Simulation(ORBIT)
    early.add_robot(1, np.r_[R1, 0, 0, 0])
    early.command_install(1, strut_id=5, start_time_s=100.0, duration_s=300.0)
    early.step_to(50.0)
    assert [e.kind for e in early.command_hold(1)] == ["aborted", "hold"]
    assert early.step_to(1000.0) == []                       # never started
    assert early.status(1).mode == Mode.HOLDING


def test_install_after_arrival_and_then_depart():
    sim = Simulation(ORBIT)
    sim.add_robot(1, np.r_[R0, 0, 0, 0])
    imps, _ = _plan(ORBIT, R0, R1, 0.0, 800.0)
    sim.command_transfer(1, imps, 800.0, task_index=2)
    sim.command_install(1, strut_id=17, start_time_s=800.0, duration_s=300.0, task_index=2)
    with pytest.raises(ValueError, match="busy"):
        sim.command_install(1, 3, 900.0, 10.0)
    # leave after the installation: a transfer committed now must depart after it
    back, _ = _plan(ORBIT, R1, R0, 1200.0, 700.0)
    with pytest.raises(ValueError, match="busy"):
        sim.command_transfer(1, _plan(ORBIT, R1, R0, 1000.0, 700.0)[0], 1700.0)
    ev = sim.step_to(1000.0)
    assert [e.kind for e in ev][-2:] == ["arrived", "install_started"]
    assert sim.status(1).mode == Mode.ASSEMBLING and sim.status(1).current_strut == 17
    ev = sim.step_to(1150.0)
    assert [e.kind for e in ev] == ["install_done"]
    assert sim.status(1).mode == Mode.HOLDING and sim.status(1).current_strut == 0
    sim.command_transfer(1, back, 1900.0, arrive_mode=Mode.IDLE)
    ev = sim.step_to(2000.0)
    assert [e.kind for e in ev] == ["departed", "impulse", "impulse", "arrived"]
    assert sim.status(1).mode == Mode.IDLE
    np.testing.assert_allclose(sim.state(1)[:3], R0, atol=1e-9)


def test_events_of_several_robots_in_time_order():
    sim = Simulation(ORBIT)
    for i, t0 in ((1, 300.0), (2, 100.0), (3, 200.0)):
        r0 = R0 + [0, 0, 5.0 * i]
        sim.add_robot(i, np.r_[r0, 0, 0, 0])
        imps, _ = _plan(ORBIT, r0, R1 + [0, 0, 5.0 * i], t0, 600.0 + 50 * i)
        sim.command_transfer(i, imps, t0 + 600.0 + 50 * i)
    ev = sim.step_to(2000.0)
    times = [e.t_s for e in ev]
    assert times == sorted(times) and len(ev) == 12
    assert [e.robot_id for e in ev[:2]] == [2, 2]
    assert {e.robot_id for e in ev if e.kind == "arrived"} == {1, 2, 3}


def test_bad_arguments():
    sim = Simulation(ORBIT, t0=50.0)
    with pytest.raises(ValueError, match="robot_id"):
        sim.add_robot(0, np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        sim.add_robot(1, [np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="6 values"):
        sim.add_robot(1, [0, 0, 0])
    sim.add_robot(1, np.zeros(6))
    with pytest.raises(ValueError, match="already exists"):
        sim.add_robot(1, np.zeros(6))
    with pytest.raises(ValueError, match="unknown"):
        sim.state(9)
    with pytest.raises(ValueError, match="before now"):
        sim.command_transfer(1, [(10.0, [0, 0, 0])], 100.0)
    with pytest.raises(ValueError, match="before the last impulse"):
        sim.command_transfer(1, [(60.0, [0, 0, 0]), (90.0, [0, 0, 0])], 80.0)
    with pytest.raises(ValueError, match="dv"):
        sim.command_transfer(1, [(60.0, [0, 0])], 80.0)
    with pytest.raises(ValueError, match="at least one"):
        sim.command_transfer(1, [], 80.0)
    sim.command_transfer(1, [(60.0, [0, 0.01, 0])], 80.0)
    sim.step_to(70.0)
    with pytest.raises(ValueError, match="transferring until 80.000 s"):
        sim.command_transfer(1, [(75.0, [0, 0, 0])], 80.0)
    with pytest.raises(ValueError, match="before the current time"):
        sim.step_to(10.0)
    with pytest.raises(ValueError, match="propagator"):
        SimulationOptions(propagator="rk4")
    with pytest.raises(ValueError, match="Orbit"):
        Simulation("leo")


def test_transfers_queue_behind_the_committed_one():
    """A transfer may be committed while the robot still flies (or will install): it is
    queued after the committed end; each arrival is measured against its own goal and
    each departure carries its own task index."""
    sim = Simulation(ORBIT)
    sim.add_robot(1, np.r_[R0, 0, 0, 0])
    out, _ = _plan(ORBIT, R0, R1, 0.0, 800.0)
    sim.command_transfer(1, out, 800.0, goal_state=np.r_[R1, 0, 0, 0], task_index=3)
    sim.command_install(1, strut_id=5, start_time_s=800.0, duration_s=100.0, task_index=3)
    back, _ = _plan(ORBIT, R1, R0, 950.0, 700.0)
    sim.command_transfer(1, back, 1650.0, goal_state=np.r_[R0, 0, 0, 0], task_index=4)
    ev = sim.step_to(1700.0)
    assert [e.kind for e in ev] == ["departed", "impulse", "impulse", "arrived",
                                    "install_started", "install_done", "departed",
                                    "impulse", "impulse", "arrived"]
    arrived = [e for e in ev if e.kind == "arrived"]
    assert all(e.miss_m < 1e-6 for e in arrived)
    assert [e.task_index for e in ev if e.kind == "departed"] == [3, 4]
    assert_allclose(sim.state(1)[:3], R0, atol=1e-6)


def test_a_plan_that_coasts_before_its_first_burn_leaves_at_its_start():
    """``t_depart`` before the first impulse: the robot drifts freely from t_depart (as
    the planner propagated it), not held until the burn."""
    sim = Simulation(ORBIT)
    sim.add_robot(1, np.r_[R0, 0, 0, 0])
    dv = np.array([0.0, 0.01, 0.0])
    sim.command_transfer(1, [(50.0, dv)], 100.0, t_depart=20.0)
    kinds = [(e.kind, e.t_s) for e in sim.step_to(100.0)]
    assert kinds[:2] == [("departed", 20.0), ("impulse", 50.0)]
    x50 = ORBIT.propagate(np.r_[R0, 0, 0, 0], 20.0, 50.0)
    x50[3:] += dv
    expect = ORBIT.propagate(x50, 50.0, 100.0)
    assert_allclose(sim.state(1)[:3], expect[:3], atol=1e-9)
    held = ORBIT.propagate(np.r_[R0, dv], 50.0, 100.0)      # what a hold until 50 s gives
    assert np.linalg.norm(held[:3] - expect[:3]) > 1e-3     # so the test tells them apart
    with pytest.raises(ValueError, match="after the first impulse"):
        sim.command_transfer(1, [(150.0, dv)], 200.0, t_depart=160.0)


def test_install_ending_at_the_next_departure_is_recorded_first():
    """An installation that ends at the very instant of the robot's next departure burn
    completes (install_done) before the robot departs (regression: the burn came first and
    the installation was silently lost)."""
    sim = Simulation(ORBIT)
    sim.add_robot(1, np.r_[R0, 0, 0, 0])
    imps, _ = _plan(ORBIT, R0, R1, 0.0, 800.0)
    sim.command_transfer(1, imps, 800.0)
    sim.command_install(1, strut_id=5, start_time_s=800.0, duration_s=200.0)
    back, _ = _plan(ORBIT, R1, R0, 1000.0, 700.0)
    sim.command_transfer(1, back, 1700.0)
    kinds = [e.kind for e in sim.step_to(1800.0)]
    assert kinds == ["departed", "impulse", "impulse", "arrived", "install_started",
                     "install_done", "departed", "impulse", "impulse", "arrived"]


def test_snapshot_restore_continues_exactly():
    """A simulator restarted from a snapshot taken mid-transfer (pickled, as the node's
    state file) ends where an uninterrupted one does: same states, modes, events."""
    import pickle

    t0, dt = 100.0, 900.0
    a = Simulation(ORBIT, t0=0.0)
    a.add_robot(1, np.r_[R0, 0, 0, 0])
    a.add_robot(2, np.r_[R1 + 5.0, 0, 0, 0])
    imps, _ = _plan(ORBIT, R0, R1, t0, dt)
    a.command_transfer(1, imps, t0 + dt, goal_state=np.r_[R1, 0, 0, 0], task_index=0)
    a.command_install(1, 7, t0 + dt + 10.0, 50.0, task_index=0)
    a.step_to(400.0)
    snap = pickle.loads(pickle.dumps(a.snapshot()))
    b = Simulation(ORBIT, t0=0.0)
    b.add_robot(1, np.r_[R0, 0, 0, 0])
    b.add_robot(2, np.r_[R1 + 5.0, 0, 0, 0])
    b.restore(snap)
    assert b.t == 400.0 and b.status(1).mode == Mode.TRANSFERRING
    ev_a = [(e.kind, e.t_s, e.strut_id) for e in a.step_to(2000.0)]
    ev_b = [(e.kind, e.t_s, e.strut_id) for e in b.step_to(2000.0)]
    assert ev_a == ev_b and ("install_done", t0 + dt + 60.0, 7) in ev_b
    for r in (1, 2):
        assert_allclose(b.state(r), a.state(r), atol=0)
        assert b.status(r).mode == a.status(r).mode
    with pytest.raises(ValueError):
        b.step_to(1000.0)                     # never backwards after a restore
