"""Installations gated on the site tolerance with station-kept holds: waiting for the robot
to come back, refusal, the bound of the wait, one installation at a time (core
simulation, core/simulation_holds.py; LVLH, SI units)."""

from __future__ import annotations

import numpy as np
import pytest

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.simulation import Mode, Simulation, SimulationOptions

PAPER = Orbit(7.2e6, 0.1)
DEPOT = np.array([-8.0, -8.0, 0.0])
GOAL = np.array([-2.0, -1.0, 0.5])
T0, FLIGHT, INSTALL = 100.0, 300.0, 60.0


def _arrive_off_site(sim: Simulation, robot_id: int, depot, goal, offset, t0=T0):
    """Command a transfer whose burns end ``offset`` (m) from its goal (a plan flown
    wrong), arriving at ``t0 + FLIGHT``."""
    arc = PAPER.two_impulse(depot, np.zeros(3), goal + offset, t0, FLIGHT)
    sim.command_transfer(robot_id, [(t0, arc.dv_depart),
                                    (t0 + FLIGHT, arc.dv_arrive_to(np.zeros(3)))],
                         t0 + FLIGHT, goal_state=np.r_[goal, 0.0, 0.0, 0.0])


def _sim(wait_s: float, *robots) -> Simulation:
    # starts 1 s before the departures: no station keeping at the depots yet, the robots
    # leave at rest and arrive where their burns take them
    sim = Simulation(PAPER, SimulationOptions(propagator="nonlinear", holds="station_keeping",
                                              site_tolerance_m=0.5, install_wait_s=wait_s),
                     t0=T0 - 1.0)
    for robot_id, depot in robots:
        sim.add_robot(robot_id, np.r_[depot, 0.0, 0.0, 0.0])
    return sim


def test_an_installation_due_off_site_waits_for_station_keeping():
    """Arriving 0.6 m from its site: the installation waits, the station keeper flies
    straight back, and the installation starts once the robot is within the tolerance,
    lasting its full duration from then on."""
    sim = _sim(120.0, (1, DEPOT))
    _arrive_off_site(sim, 1, DEPOT, GOAL, [0.6, 0.0, 0.0])
    due = T0 + FLIGHT
    sim.command_install(1, 11, due, INSTALL, task_index=0)
    events = sim.step_to(due + 300.0)
    kinds = [e.kind for e in events if e.kind.startswith("install")]
    assert kinds == ["install_waiting", "install_started", "install_done"]
    waiting, started, done = (next(e for e in events if e.kind == k) for k in kinds)
    assert waiting.t_s == due and waiting.miss_m > 0.5 and waiting.strut_id == 11
    assert "from its site" in waiting.message
    back = [e for e in events if e.purpose == "station_keeping" and e.t_s == due]
    assert back, "the station keeper returns at once"
    assert due < started.t_s <= due + 120.0 and started.miss_m <= 0.5
    assert "late" in started.message
    assert done.t_s == pytest.approx(started.t_s + INSTALL)
    assert 0.0 < done.miss_m < 0.5 and done.strut_id == 11
    assert sim.scene.installed == [11]
    assert sim.status(1).mode == Mode.HOLDING


def test_without_a_wait_an_off_site_installation_is_refused_at_once():
    sim = _sim(0.0, (1, DEPOT))
    _arrive_off_site(sim, 1, DEPOT, GOAL, [0.6, 0.0, 0.0])
    sim.command_install(1, 11, T0 + FLIGHT, INSTALL, task_index=0)
    events = sim.step_to(T0 + FLIGHT + 100.0)
    refused = [e for e in events if e.kind == "install_refused"]
    assert len(refused) == 1 and refused[0].t_s == T0 + FLIGHT
    assert refused[0].strut_id == 11 and "from its site" in refused[0].message
    assert not [e for e in events if e.kind in ("install_started", "install_done")]
    # station keeping brings it back: a later installation runs
    sim.command_install(1, 11, 900.0, INSTALL, task_index=0)
    events = sim.step_to(1000.0)
    assert [e.kind for e in events if e.kind.startswith("install")] == \
        ["install_started", "install_done"]


def test_the_wait_never_reaches_past_the_robots_next_departure():
    """1.5 m off its site, 20 s of slack before its next committed departure: refused
    after 20 s, and the next transfer leaves on time."""
    sim = _sim(120.0, (1, DEPOT))
    _arrive_off_site(sim, 1, DEPOT, GOAL, [1.5, 0.0, 0.0])
    due = T0 + FLIGHT
    sim.command_install(1, 11, due, INSTALL, task_index=0)
    leave = due + INSTALL + 20.0
    arc = PAPER.two_impulse(GOAL, np.zeros(3), DEPOT, leave, FLIGHT)
    sim.command_transfer(1, [(leave, arc.dv_depart),
                             (leave + FLIGHT, arc.dv_arrive_to(np.zeros(3)))],
                         leave + FLIGHT, goal_state=np.r_[DEPOT, 0.0, 0.0, 0.0])
    events = sim.step_to(leave + 1.0)
    refused = [e for e in events if e.kind == "install_refused"]
    assert len(refused) == 1 and due < refused[0].t_s <= due + 20.0
    assert "after waiting" in refused[0].message
    departed = [e.t_s for e in events if e.kind == "departed"]
    assert departed == [T0, leave]


def test_installations_stay_one_at_a_time_when_one_starts_late():
    """Robot 1's installation starts late; robot 2's, due at robot 1's scheduled end,
    waits until robot 1's is done: they never overlap."""
    other_depot, other_goal = np.array([8.0, -8.0, 0.0]), np.array([2.0, -1.0, 0.5])
    sim = _sim(120.0, (1, DEPOT), (2, other_depot))
    _arrive_off_site(sim, 1, DEPOT, GOAL, [0.6, 0.0, 0.0])
    _arrive_off_site(sim, 2, other_depot, other_goal, [0.0, 0.0, 0.0])
    due = T0 + FLIGHT
    sim.command_install(1, 11, due, INSTALL, task_index=0)
    sim.command_install(2, 12, due + INSTALL, INSTALL, task_index=1)
    events = sim.step_to(due + 400.0)
    spans = {}
    for e in events:
        if e.kind == "install_started":
            spans[e.strut_id] = [e.t_s, None]
        elif e.kind == "install_done":
            spans[e.strut_id][1] = e.t_s
    assert set(spans) == {11, 12}
    assert spans[11][0] > due                          # robot 1 started late
    waiting = [e for e in events if e.kind == "install_waiting" and e.robot_id == 2]
    assert waiting and "robot 1 is installing" in waiting[0].message
    assert spans[12][0] >= spans[11][1]                # robot 2 waited for it
    assert spans[12][1] == pytest.approx(spans[12][0] + INSTALL)


def test_a_robot_leaving_its_site_while_installing_interrupts_the_installation():
    """Held inside a keep-out sphere no station-keeping burn is allowed: the robot drifts
    off its site during a long installation, which is interrupted, not installed."""
    from truss_assembly.core.scene import Scene

    site = np.array([-3.0, 2.0, 1.0])
    sim = Simulation(PAPER, SimulationOptions(propagator="nonlinear", holds="station_keeping",
                                              site_tolerance_m=0.5),
                     scene=Scene(spheres=[(site, 2.0)]))
    sim.add_robot(1, np.r_[site, 0.0, 0.0, 0.0])
    sim.command_install(1, 5, 10.0, 900.0, task_index=2)
    events = sim.step_to(1000.0)
    kinds = [e.kind for e in events if e.kind.startswith("install")]
    assert kinds == ["install_started", "install_interrupted"]
    cut = next(e for e in events if e.kind == "install_interrupted")
    assert cut.strut_id == 5 and cut.miss_m > 0.5 and cut.mode == Mode.HOLDING
    assert "interrupted" in cut.message and 10.0 < cut.t_s < 900.0
    assert sim.scene.installed == [] and sim.status(1).current_strut == 0
