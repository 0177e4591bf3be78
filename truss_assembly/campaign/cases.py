"""One campaign case, run in-process: a seeded mission and its results row (no Dask here).

Frame and units of the row: target LVLH, SI units (m, m/s, s).

:func:`run_campaign_case` loads the case's cell config, sets the grid point's
cell-config parameters in it (:func:`~truss_assembly.campaign.parameters.with_overrides`),
then runs

* ``mode: scenario`` -- :func:`truss_assembly.core.montecarlo.run_case` (a random mission
  drawn from the seed) with the point's :class:`MonteCarloOptions` fields and the
  config's planner and robots as the planner base;
* ``mode: cell`` -- :func:`truss_assembly.core.cell_run.run_cell` (the config's truss and
  cell: sequence, execute, verify) with the seed as the sequencer seed and the
  plan-request base seed.

The row's grid columns are read back from the objects the run used
(:func:`~truss_assembly.campaign.parameters.read_back`), as are the robot count, the
orbit, the start time, the seeds and the truss; a read-back value that is not the one
asked is an error. Any exception becomes the row's ``error`` (one line): a case always
gives a row.
"""

from __future__ import annotations

import math
import time
import traceback
from collections import Counter
from typing import Any

from truss_assembly.campaign.parameters import (
    NOT_COMPARED,
    RunObjects,
    monte_carlo_options,
    read_back,
    same_value,
    split_point,
    to_text,
    with_overrides,
)
from truss_assembly.campaign.spec import CampaignCase
from truss_assembly.core.config import load_cell_config
from truss_assembly.core.verify import KINDS

#: a flown mission's Simulation options, read back: column -> (options path)
FLOWN_COLUMNS = ("flown_propagator", "flown_j2", "flown_burn_magnitude_sigma",
                 "flown_burn_pointing_sigma_rad", "flown_min_impulse_bit_mps",
                 "flown_nav_position_sigma_m", "flown_nav_velocity_sigma_mps",
                 "flown_dispersion_seed")

#: columns of every row after the grid's (grid columns sit between ``seed`` and these)
ROW_COLUMNS = (
    "robots", "struts_total", "struts_assembled", "completed", "message",
    "violations", "violation_kinds", "violation_details", "delta_v_mps", "makespan_s",
    # (cell mode: the sequencer's time model for the same mission, s)
    "predicted_makespan_s", "transfers", "burns", "min_clearance_m", "min_separation_m",
    "min_plume_gap_m",
    "max_goal_miss_m", "orbit_a_m", "orbit_e", "t0_s", "truss", "obstacles",
    "sequencer_seed", "plan_seed", "sequence_wall_s", "plan_wall_s", "verify_wall_s",
    # flown missions (MonteCarloOptions.execution: flown): executed Delta-V by purpose
    # (m/s), the true arrival misses and site errors (m), re-plans, the uncertainty pad (m)
    "nominal_delta_v_mps", "correction_delta_v_mps", "station_keeping_delta_v_mps",
    "max_arrival_miss_m", "max_site_error_m", "replans_from_here", "uncertainty_pad_m",
    # ... and what its Simulation flew with, read back from it (not from the generator)
    *FLOWN_COLUMNS,
    "wall_s", "worker", "error")
HEAD_COLUMNS = ("case_id", "mode", "point", "seed")


def columns(grid_names) -> list[str]:
    """The results columns of a campaign with grid names ``grid_names``."""
    clash = [n for n in grid_names if n in HEAD_COLUMNS or n in ROW_COLUMNS]
    if clash:
        raise ValueError(f"grid name {clash[0]!r} is a results column")
    return list(HEAD_COLUMNS) + list(grid_names) + list(ROW_COLUMNS)


def _one_line(text: str, limit: int = 500) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def run_campaign_case(case: CampaignCase, worker: str = "") -> dict[str, str]:
    """Run ``case`` (module doc) and return its row: every column -> text (empty where
    the run did not get that far)."""
    wall = time.perf_counter()
    row: dict[str, Any] = {"case_id": case.case_id, "mode": case.mode,
                           "point": case.point_label, "seed": case.seed, "completed": False,
                           "worker": worker}
    try:
        fields, params = split_point(dict(case.point))
        cfg = with_overrides(load_cell_config(case.config_path), params)
        if case.mode == "scenario":
            objs = _scenario(case, cfg, fields, row)
        else:
            objs = _cell(case, cfg, row)
        wrong = []
        for name, asked in case.point:
            ran = read_back(case.mode, name, objs)
            row[name] = ran
            if name not in NOT_COMPARED and not same_value(asked, ran):
                wrong.append(f"{name}: asked {asked!r}, ran with {ran!r}")
        if wrong:
            row["error"] = "ran with other parameters than asked: " + "; ".join(wrong)
    except Exception as exc:  # noqa: BLE001 - a case always gives a row
        where = traceback.extract_tb(exc.__traceback__)[-1]
        row["error"] = _one_line(f"{type(exc).__name__}: {exc} "
                                 f"({where.filename.rsplit('/', 1)[-1]}:{where.lineno})")
    row["wall_s"] = time.perf_counter() - wall
    out = dict.fromkeys(columns([name for name, _value in case.point]), "")
    out.update({k: _one_line(v or "") if k in ("message", "error") else to_text(v)
                for k, v in row.items()})
    return out


def _scenario(case: CampaignCase, cfg, fields: dict, row: dict) -> RunObjects:
    from truss_assembly.core import cell_config
    from truss_assembly.core.montecarlo import run_case

    res = run_case(case.seed, monte_carlo_options(fields),
                   planner_base=cell_config.planner_options(cfg))
    _figures(row, res)
    row.update(robots=res.n_robots, struts_total=res.n_struts, orbit_a_m=res.orbit.a,
               orbit_e=res.orbit.e, t0_s=res.t0_s, obstacles=res.n_obstacles,
               plan_seed=res.coordination_options.base_seed)
    row.update(flown_columns(res.simulation_options))
    return RunObjects(planner=res.planner_options, orbit=res.orbit,
                      coordination=res.coordination_options, monte_carlo=res.options)


def _cell(case: CampaignCase, cfg, row: dict) -> RunObjects:
    from truss_assembly.core.cell_run import run_cell

    res = run_cell(cfg, seed=case.seed)
    setup = res.setup
    _figures(row, res)
    row.update(robots=len(setup.depots), struts_total=res.struts_total,
               orbit_a_m=setup.orbit.a, orbit_e=setup.orbit.e, t0_s=setup.t0_s,
               truss=setup.truss.name, obstacles=len(setup.static_keep_outs),
               sequencer_seed=setup.sequencer_seed,
               plan_seed=setup.coordination_options.base_seed,
               sequence_wall_s=res.sequence_wall_s,
               predicted_makespan_s=res.predicted_makespan_s)
    return RunObjects(planner=setup.planner_options, orbit=setup.orbit,
                      coordination=setup.coordination_options, cell=setup)


def flown_columns(options) -> dict[str, Any]:
    """The FLOWN_COLUMNS of a Simulation's ``options`` (``SimulationOptions``; ``None``: a
    mission that was not flown, every column empty)."""
    if options is None:
        return {}
    disp = options.dispersions
    return {"flown_propagator": options.propagator, "flown_j2": options.j2,
            "flown_burn_magnitude_sigma": disp.burn_magnitude_sigma if disp.enabled else 0.0,
            "flown_burn_pointing_sigma_rad":
                disp.burn_pointing_sigma_rad if disp.enabled else 0.0,
            "flown_min_impulse_bit_mps": disp.min_impulse_bit_mps if disp.enabled else 0.0,
            "flown_nav_position_sigma_m": disp.nav_position_sigma_m if disp.enabled else 0.0,
            "flown_nav_velocity_sigma_mps":
                disp.nav_velocity_sigma_mps if disp.enabled else 0.0,
            "flown_dispersion_seed": disp.seed if disp.enabled else ""}


def _figures(row: dict, res) -> None:
    """The mission's figures (a CaseResult or a CellRunResult)."""
    ver = res.verification
    kinds = Counter(v.kind for v in res.violations)
    row.update(
        completed=bool(res.success), message=res.message,
        struts_assembled=res.struts_assembled, violations=len(res.violations),
        violation_kinds=";".join(f"{k}:{kinds[k]}" for k in KINDS if kinds.get(k)),
        violation_details="; ".join(str(v) for v in res.violations[:3]),
        delta_v_mps=res.delta_v_mps,
        makespan_s=res.makespan_s if math.isfinite(res.makespan_s) else None,
        transfers=res.n_transfers, plan_wall_s=res.plan_wall_s,
        verify_wall_s=res.verify_wall_s)
    for name in ("nominal_delta_v_mps", "correction_delta_v_mps",
                 "station_keeping_delta_v_mps", "max_arrival_miss_m", "max_site_error_m",
                 "replans_from_here", "uncertainty_pad_m"):
        value = getattr(res, name, None)
        if value is not None and not (isinstance(value, float) and math.isnan(value)):
            row[name] = value
    if ver is not None:
        row.update(burns=ver.n_burns, min_clearance_m=ver.min_clearance_m,
                   min_separation_m=ver.min_separation_m,
                   min_plume_gap_m=ver.min_plume_gap_m, max_goal_miss_m=ver.max_goal_miss_m)


def failed(row: dict) -> bool:
    """A row counts as failed when its mission did not complete or it has an error."""
    return row.get("completed") != "true" or bool(row.get("error"))
