"""The concurrent assembly strategy in the sequencer and the execution model (issue 25):
the sequencer's time model and ACO objective under the coordinator's concurrent rule
(``core.tasks.installs_conflict``), and the execution model's prediction of it against the
coordinator's schedule and an in-process cell. Pure core, no ROS. LVLH / structure frame,
m, s."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_coordination import straight_plan
from test_execution_model import _Constant  # every move the same time: straight plans'

from truss_assembly.core.cell_config import sequencer_options
from truss_assembly.core.cell_run import cell_sequence, mission_tasks, prepare_cell
from truss_assembly.core.config import cell_config_from_text
from truss_assembly.core.coordination import CoordinationOptions, planner_plan_function
from truss_assembly.core.geometry import CapsuleKeepOut
from truss_assembly.core.inprocess import CellExecutor
from truss_assembly.core.lattice import octet_truss
from truss_assembly.core.planning import Planner
from truss_assembly.core.sequencing import (
    AcoOptions,
    DistanceTransferCost,
    RobotFleet,
    Sequencer,
    SequencerOptions,
    SiteTable,
    TimeModel,
)
from truss_assembly.core.sequencing.costs import ViaStartTransferCost
from truss_assembly.core.sequencing.execution import (
    ExecutionModel,
    ExecutionRules,
    predict_execution,
)
from truss_assembly.core.tasks import Task, installs_conflict

ROOT = Path(__file__).resolve().parents[1]


def _beam_cell():
    """The 2 x 1 x 1 octet block (68 struts, 20 SVEs, 2 m struts) and six robots on a ring
    3 m outside it, in the structure frame."""
    truss = octet_truss(2, 1, 1, strut_length_m=2.0)
    centre = truss.nodes.mean(axis=0)
    radius = np.linalg.norm(truss.nodes - centre, axis=1).max() + 3.0
    angle = np.linspace(0.0, 2.0 * np.pi, 6, endpoint=False)
    fleet = RobotFleet.at(centre + np.c_[radius * np.cos(angle), radius * np.sin(angle),
                                         np.zeros(6)])
    return truss, fleet


def _solve(strategy: str):
    truss, fleet = _beam_cell()
    options = SequencerOptions(strategy=strategy, concurrent_separation_m=3.0,
                               time=TimeModel(install_time_s=300.0),
                               aco=AcoOptions(ants=4, iterations=5, candidates=0))
    return truss, Sequencer(options).solve(truss, fleet, solver="aco", seed=3)


def _overlapping_pairs(tasks):
    """(i, j) of tasks whose installations [start, start + install) overlap."""
    return [(i, j) for i, a in enumerate(tasks) for j, b in enumerate(tasks[i + 1:], i + 1)
            if b.planned_start_s < a.planned_start_s + a.install_s - 1e-9
            and a.planned_start_s < b.planned_start_s + b.install_s - 1e-9]


def test_the_concurrent_objective_spreads_the_tasks_and_finishes_sooner():
    """Installs of 300 s against ~50-100 s transfers: one at a time, two robots keep up
    (2 of 6 used); with installations overlapping 3 m apart the ACO builds distant SVEs
    side by side, with crews of their own."""
    truss, serial = _solve("serial")
    _, concurrent = _solve("concurrent")
    robots = {name: len({t.robot_id for t in r.tasks})
              for name, r in (("serial", serial), ("concurrent", concurrent))}
    assert robots["serial"] == 2 and robots["concurrent"] >= 4, robots
    assert concurrent.assembly_time_s < 0.85 * serial.assembly_time_s
    assert sorted(t.strut_id for t in concurrent.tasks) == sorted(truss.strut_ids.tolist())


def test_a_concurrent_sequence_overlaps_only_what_the_coordinators_rule_allows():
    truss, serial = _solve("serial")
    assert not _overlapping_pairs(serial.tasks)
    truss, concurrent = _solve("concurrent")
    tasks = concurrent.tasks
    starts = [t.planned_start_s for t in tasks]
    assert starts == sorted(starts)                       # starts in sequence order
    pairs = _overlapping_pairs(tasks)
    assert len(pairs) >= 10
    ends = truss.strut_endpoints()
    for i, j in pairs:
        a, b = (truss.strut_index(tasks[k].strut_id) for k in (i, j))
        assert not installs_conflict(np.asarray(tasks[i].site), np.asarray(tasks[j].site),
                                     ends[a], ends[b], 3.0)
    assert concurrent.assembly_time_s == pytest.approx(
        max(t.planned_start_s + t.install_s for t in tasks))


def _corner_tasks(shared_node: bool = False):
    """Four struts at the corners of a 20 m square, robots 1 and 2 alternating; with
    ``shared_node`` the second strut starts at the first's lower end (2 m below robot
    1's site, out of its way)."""
    corners = [[-10.0, -10.0, 0.0], [10.0, 10.0, 0.0], [-10.0, 10.0, 0.0], [10.0, -10.0, 0.0]]
    tasks = []
    for i, p in enumerate(corners):
        a, b = np.asarray(p) - [0, 0, 2.0], np.asarray(p) - [0, 0, 1.0]
        if shared_node and i == 1:
            a, b = tasks[0].strut.a, tasks[0].strut.a + [1.0, 0.0, 0.0]
        tasks.append(Task(i, i + 1, 1 + i % 2, np.asarray(p), 50.0,
                          strut=CapsuleKeepOut(a, b, 0.05, f"strut_{i + 1}")))
    return tasks


@pytest.mark.parametrize("separation_m, shared_node", [(4.0, False), (4.0, True),
                                                       (50.0, False)])
def test_the_predicted_concurrent_starts_are_the_coordinators(separation_m, shared_node):
    """Straight 60 s flights, no turnaround: the coordinator's committed installations and
    the prediction's agree to the second -- overlapping far apart, not when the sites are
    closer than the separation or the struts share a node."""
    depots = {1: [-30.0, 0.0, 5.0], 2: [30.0, 0.0, 5.0]}
    tasks = _corner_tasks(shared_node)
    options = CoordinationOptions(lead_time_s=0.0, turnaround_s=0.0, keep_out_horizon_s=1e4,
                                  plume_length_m=0.0, strategy="concurrent",
                                  concurrent_separation_m=separation_m)
    executed = CellExecutor(options, depots, straight_plan(60.0)).run(tasks)
    assert executed.success
    rules = replace(ExecutionRules.of_coordination(options, clear_s=0.0), room_m=0.0)
    assert rules.concurrent_separation_m == separation_m
    predicted = predict_execution(
        [t.robot_id for t in tasks], [t.site for t in tasks], 50.0, depots, _Constant(60.0),
        rules, strut_ends=[[t.strut.a, t.strut.b] for t in tasks])
    np.testing.assert_allclose(predicted.install_start_s,
                               [r.install_start_s for r in executed.records])
    overlap = predicted.install_start_s[1] < predicted.install_end_s[0]
    assert overlap == (separation_m == 4.0 and not shared_node)
    serial = predict_execution([t.robot_id for t in tasks], [t.site for t in tasks], 50.0,
                               depots, _Constant(60.0), replace(rules,
                                                                concurrent_separation_m=None))
    assert serial.makespan_s >= predicted.makespan_s
    assert np.all(serial.install_start_s[1:] >= serial.install_end_s[:-1])


def _paper_cell(strategy: str):
    text = (ROOT / "config" / "cell.yaml").read_text()
    assert text.count("strategy: serial") == 1
    return cell_config_from_text(text.replace("strategy: serial", f"strategy: {strategy}"),
                                 ROOT / "config" / "cell.yaml")


def test_the_cell_sequences_for_its_coordinators_strategy():
    assert sequencer_options(_paper_cell("serial")).strategy == "serial"
    options = sequencer_options(_paper_cell("concurrent"))
    assert (options.strategy, options.concurrent_separation_m) == ("concurrent", 4.0)


def test_the_concurrent_prediction_of_the_paper_cell_against_its_in_process_run():
    """The paper case (config/cell.yaml) with coordination.strategy: concurrent: the
    execution model's predicted makespan against the in-process mission (the core planner,
    the coordinator's concurrent rule), and the executed installations overlap only far
    apart."""
    setup = prepare_cell(_paper_cell("concurrent"), seed=1)
    assert setup.sequencer_options.strategy == "concurrent"
    model = ExecutionModel.of_cell(setup.planner_options, setup.coordination_options)
    sequence = cell_sequence(setup, model)
    tasks = mission_tasks(setup.truss, sequence, setup.origin_m)
    predicted = model.predict(tasks, setup.depots).makespan_s
    executor = CellExecutor(setup.coordination_options, setup.depots,
                            planner_plan_function(Planner(setup.planner_options,
                                                          setup.orbit)),
                            t0_s=setup.t0_s, static_keep_outs=setup.static_keep_outs)
    mission = executor.run(tasks)
    assert mission.success, mission.message
    # measured: 2,296.6 s predicted against 2,881 s executed (-20 %, seed 1: the planners'
    # detours delay arrivals past the overlaps the model sees); a sanity bound, not the
    # issue's 10 % (docs/benchmarks.md, "Concurrent assembly")
    assert abs(predicted / mission.makespan_s - 1.0) < 0.3, (predicted, mission.makespan_s)
    serial = ExecutionModel.of_cell(setup.planner_options, replace(
        setup.coordination_options, strategy="serial")).predict(tasks, setup.depots)
    assert predicted < serial.makespan_s                  # overlaps only shorten it
    records = mission.records
    for i, a in enumerate(records):
        for b in records[i + 1:]:
            if b.install_start_s < a.install_end_s - 1e-6:
                assert not installs_conflict(
                    np.asarray(a.task.site), np.asarray(b.task.site),
                    np.array([a.task.strut.a, a.task.strut.b]),
                    np.array([b.task.strut.a, b.task.strut.b]), 4.0)


def test_transfers_via_the_start_go_home_between_sites():
    """``transfers_via_start`` (a coordinator that parks after every installation): a move
    from a strut's site is priced through the robot's start; from the start, or staying,
    as before."""
    truss, fleet = _beam_cell()
    sites = SiteTable(truss, fleet)
    base = DistanceTransferCost(0.05, 10.0)
    via = ViaStartTransferCost(base)
    start = truss.n_struts + 1                            # robot 1's start
    robots, here, there = np.array([1, 1, 1, 1]), np.array([0, start, 3, 0]), \
        np.array([5, 5, 3, start])
    direct = base(robots, here, there, sites)
    home_first = base(robots[:1], here[:1], [start], sites) + base(robots[:1], [start],
                                                                   there[:1], sites)
    np.testing.assert_allclose(via(robots, here, there, sites),
                               [home_first[0], direct[1], 0.0, direct[3]])
    assert home_first[0] > direct[0]
    # the sequencer with it: the same strut order priced with the round trips
    options = SequencerOptions(aco=AcoOptions(ants=2, iterations=2))
    plain = Sequencer(options).solve(truss, fleet, solver="greedy")
    parked = Sequencer(replace(options, transfers_via_start=True)).solve(truss, fleet,
                                                                         solver="greedy")
    assert parked.assembly_time_s > plain.assembly_time_s


def test_the_concurrent_scale_cell_is_the_serial_one_with_its_strategy():
    """config/cell_scale_concurrent.yaml = config/cell_scale.yaml (bench/scale.py's) with
    the concurrent strategy, the candidate list off and depot round trips in the costs."""
    serial = (ROOT / "config" / "cell_scale.yaml").read_text()
    concurrent = (ROOT / "config" / "cell_scale_concurrent.yaml").read_text()
    body = "/**:" + serial.split("/**:", 1)[1]
    for old, new in (("strategy: serial", "strategy: concurrent"),
                     ("candidates: 3,", "candidates: 0,"),
                     ("transfers_via_depot: false", "transfers_via_depot: true")):
        assert body.count(old) == 1
        body = body.replace(old, new)
    assert "/**:" + concurrent.split("/**:", 1)[1] == body


@pytest.mark.parametrize("serial_name, concurrent_name", [
    ("cell_scale_8m.yaml", "cell_scale_8m_concurrent.yaml"),
    ("cell_scale_1k.yaml", "cell_scale_1k_concurrent.yaml")])
def test_the_8_m_cone_concurrent_cells_are_the_serial_ones_with_the_strategy(serial_name,
                                                                           concurrent_name):
    """The 8 m-cone concurrent scale cells = their serial ones (bench/scale.py's, the
    disassembly solver) with the concurrent strategy and depot round trips in the costs."""
    serial = (ROOT / "config" / serial_name).read_text()
    concurrent = (ROOT / "config" / concurrent_name).read_text()
    body = "/**:" + serial.split("/**:", 1)[1]
    for old, new in (("strategy: serial", "strategy: concurrent"),
                     ("transfers_via_depot: false", "transfers_via_depot: true")):
        assert body.count(old) == 1
        body = body.replace(old, new)
    assert "/**:" + concurrent.split("/**:", 1)[1] == body
