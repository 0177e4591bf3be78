"""``truss-cell sequence FILE [--config CELL] --json`` (issue 25): the sequencer as the
cell's sequencer node runs it, with the model's predicted makespan and the number of
sites in its order without plume-free access (core/access.py ``sequence_access``).
Pure core + the command's ``main(argv)``: no ROS. Structure frame / LVLH, m, s."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from truss_assembly import cli
from truss_assembly.core.access import AccessOptions, access_report, sequence_access
from truss_assembly.core.cell_config import (
    access_options,
    execution_model,
    fleet_of_cell,
    sequencer_settings,
)
from truss_assembly.core.config import load_cell_config
from truss_assembly.core.errors import UserError
from truss_assembly.core.lattice import octet_truss
from truss_assembly.core.tasks import Task
from truss_assembly.core.truss import load_truss

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "trusses" / "paper_case.yaml"
BLOCK = ROOT / "config" / "trusses" / "octet_2x2x2_4m.yaml"


def _sequence_json(capsys, *argv) -> dict:
    assert cli.main(["sequence", *map(str, argv), "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1                      # one JSON object, one line
    return json.loads(out)


def _check_order(data: dict, truss, robots: list[int]) -> None:
    struts = [t["strut"] for t in data["tasks"]]
    assert sorted(struts) == sorted(int(s) for s in truss.strut_ids)      # each once
    assert {t["robot"] for t in data["tasks"]} <= set(robots)
    assert sorted(data["sve_order"]) == sorted(truss.sve_ids)
    ends = [t["planned_start_s"] + t["planned_duration_s"] for t in data["tasks"]]
    assert data["assembly_time_s"] == pytest.approx(max(ends))
    # the execution model's prediction: every installation one after the other at least
    installs = sum(t["planned_duration_s"] for t in data["tasks"])
    assert data["predicted_makespan_s"] > installs


def test_paper_case_with_the_default_cell(capsys):
    """The paper case under config/cell.yaml: its 3 robots, static sites, the 8 m cone;
    the ACO's documented optimum (docs/benchmarks.md, Mission sequencing), the execution
    model's prediction of the same sequence, and every site accessible."""
    data = _sequence_json(capsys, PAPER)
    truss = load_truss(PAPER)
    _check_order(data, truss, [1, 2, 3])
    assert data["robots"] == [1, 2, 3]
    assert data["assembly_time_s"] == pytest.approx(1754.68, abs=0.01)
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    tasks = [Task(index=t["index"], strut_id=t["strut"], robot_id=t["robot"],
                  site=tuple(t["site"]), install_s=t["planned_duration_s"])
             for t in data["tasks"]]
    fleet = fleet_of_cell(cfg)
    origin = cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0], kind=list)
    again = execution_model(cfg).predict(tasks, dict(zip(fleet.ids, fleet.start_xyz)), origin)
    assert data["predicted_makespan_s"] == pytest.approx(again.makespan_s, rel=1e-12)
    assert data["make_room_moves"] == again.make_room_moves
    # bench/time_model.py: in-process runs of this cell took 2513-3409 s (seeds 1-5)
    assert 2300.0 < data["predicted_makespan_s"] < 3500.0
    assert (data["sites"], data["strategy"], data["transfer_costs"]) == \
        ("static", "serial", "distance")
    assert data["plume_length_m"] == 8.0
    assert data["inaccessible_sites"] == 0 and data["inaccessible"] == []


def _scale_config(tmp_path, plume_length_m: float, sites: str = "access") -> Path:
    """config/cell_scale.yaml (10 robots, the 240-strut block) with the exhaust cone
    ``plume_length_m`` long and site policy ``sites``."""
    cfg = yaml.safe_load((ROOT / "config" / "cell_scale.yaml").read_text())
    shared = cfg["/**"]["ros__parameters"]
    shared["robots"]["plume_length_m"] = plume_length_m
    shared["cell"]["truss_file"] = str(BLOCK)
    cfg["sequencer"]["ros__parameters"]["sequencer"]["sites"] = sites
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.slow
def test_240_strut_block_with_the_8_m_cone(capsys, tmp_path):
    """The 240-strut block, 10 robots, access sites, the cell's 8 m cone with the 4 m
    scale cell's colony (it does not judge access while ordering): the command counts
    the sites without plume-free access in and out as the access diagnostic does on the
    order, robots and sites it printed, and the execution model predicts more than the
    sequencer's model."""
    cfg = _scale_config(tmp_path, 8.0)
    data = _sequence_json(capsys, BLOCK, "--config", cfg)
    truss = load_truss(BLOCK)
    _check_order(data, truss, list(range(1, 11)))
    assert (data["sites"], data["plume_length_m"]) == ("access", 8.0)
    opts = access_options(load_cell_config(cfg))
    order = [truss.strut_index(t["strut"]) for t in data["tasks"]]
    sites = np.array(truss.strut_sites())
    sites[order] = [t["site"] for t in data["tasks"]]
    judged = access_report(truss, order, sites, opts, robots=[t["robot"] for t in data["tasks"]])
    assert data["inaccessible_sites"] == len(judged.inaccessible(opts, departure=True))
    assert data["inaccessible_on_arrival"] == len(judged.inaccessible(opts))
    assert data["inaccessible_on_arrival"] <= data["inaccessible_sites"]
    assert [e["position"] for e in data["inaccessible"]] == \
        judged.inaccessible(opts, departure=True).tolist()
    assert data["predicted_makespan_s"] > data["assembly_time_s"]


@pytest.mark.slow
def test_the_8_m_cone_scale_cell_leaves_every_site_accessible(capsys):
    """config/cell_scale_8m.yaml (the 240-strut block, 10 robots parking after each
    installation, the 8 m cone, the disassembly solver): no site of the order lacks
    plume-free access in or out (issue 25's "access is never inaccessible"), by the
    command's count and by the access diagnostic on what it printed."""
    cfg = ROOT / "config" / "cell_scale_8m.yaml"
    data = _sequence_json(capsys, BLOCK, "--config", cfg)
    truss = load_truss(BLOCK)
    _check_order(data, truss, list(range(1, 11)))
    opts = access_options(load_cell_config(cfg))
    assert opts.park_after_installs == 1 and opts.plume_length_m == 8.0
    order = [truss.strut_index(t["strut"]) for t in data["tasks"]]
    sites = np.array(truss.strut_sites())
    sites[order] = [t["site"] for t in data["tasks"]]
    judged = access_report(truss, order, sites, opts, robots=[t["robot"] for t in data["tasks"]])
    assert data["inaccessible_sites"] == 0 == len(judged.inaccessible(opts, departure=True))


def test_the_command_takes_the_cells_settings(tmp_path):
    """Site policy, seed, solver and the cone come from the config's sequencer and
    robots sections; planner costs (the planner nodes) are refused with the field."""
    cfg = load_cell_config(_scale_config(tmp_path, 6.0))
    settings = sequencer_settings(cfg)
    assert (settings.solver, settings.sites, settings.transfer_costs, settings.seed) == \
        ("aco", "access", "distance", 1)
    assert settings.access.plume_length_m == 6.0
    assert settings.access.plume_half_angle_rad == pytest.approx(0.2618)
    raw = yaml.safe_load((ROOT / "config" / "cell.yaml").read_text())
    raw["sequencer"]["ros__parameters"]["sequencer"]["transfer_costs"] = "planner"
    path = tmp_path / "planner.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(UserError, match="transfer_costs"):
        cli_args = cli.build_parser().parse_args(["sequence", str(PAPER), "--config",
                                                  str(path)])
        cli_args.func(cli_args)
    raw["sequencer"]["ros__parameters"]["sequencer"]["sites"] = "nearest"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(UserError, match="sequencer.sites"):
        sequencer_settings(load_cell_config(path))


def test_sequence_access_judges_the_tasks_own_sites_in_their_order():
    """A site on the axis of a strut installed before it is inaccessible; the same task
    with its site moved out of the way is not; struts in place before the sequence
    count; the order is the tasks', not the truss file's."""
    truss = octet_truss(1, 1, 1, 4.0)
    opts = AccessOptions(plume_length_m=8.0, plume_half_angle_rad=0.2618)
    first, second = int(truss.strut_ids[0]), int(truss.strut_ids[-1])
    ends = truss.strut_endpoints()
    far = truss.strut_sites()
    on_first = 0.5 * (ends[0, 0] + ends[0, 1])     # the middle of the first strut's axis

    def task(i, strut, site):
        return Task(index=i, strut_id=strut, robot_id=1 + i,
                    site=tuple(float(v) for v in site), install_s=60.0)

    blocked = [task(0, first, far[0]), task(1, second, on_first)]
    rep = sequence_access(truss, blocked, opts)
    assert rep.order.tolist() == [0, truss.n_struts - 1]
    assert rep.inaccessible(opts).tolist() == [1]
    assert rep.clearance_m[truss.n_struts - 1] == pytest.approx(0.0, abs=1e-9)
    # reversed: the blocked site comes first, nothing is in place yet
    assert 0 not in sequence_access(truss, blocked[::-1], opts).inaccessible(opts).tolist()
    # the same site with the first strut in place before the sequence
    alone = [task(0, second, on_first)]
    assert sequence_access(truss, alone, opts).inaccessible(opts).tolist() == []
    assert sequence_access(truss, alone, opts, installed=[first]).inaccessible(opts).tolist() \
        == [0]
    clear = [task(0, first, far[0]), task(1, second, far[-1])]
    np.testing.assert_allclose(sequence_access(truss, clear, opts).sites, far)
