"""``truss-cell sequence TRUSS.yaml``: plan a mission sequence (paper section 3, Table 5).

Runs the sequencer as the cell's sequencer node would (``--config``, default
``config/cell.yaml``): its robots at their depots (``cell.num_robots``,
``robots.depot_positions_m``, ``cell.truss_origin_m``), its options (``crew.*``,
``aco.*``, ``time.*``), solver (``sequencer.solver``), seed (``aco.seed``) and site policy
(``sequencer.sites`` with ``access.*`` and the robots' exhaust cone ``robots.plume_*``).
``sequencer.transfer_costs: planner`` needs the planner nodes and is refused.

Then judges the sequence's sites as they will be flown (its order, robots and the sites
its tasks name) with :func:`truss_assembly.core.access.sequence_access` -- what
``bench/access.py`` measures: a site is inaccessible when it is closer than
``access.clearance_m`` to a strut in place or has no straight corridor of half-width
``access.corridor_m`` to open space whose burn's exhaust cone misses the struts in place,
on arrival (struts installed before it) or while held and on leaving (until its robot's
next installation).

Prints a Table-5-like table (one row per SVE: direction and (strut, robot) pairs in
execution order), the model's assembly time, the predicted makespan and the access
count; ``--json`` prints one JSON object instead: ``solver``, ``seed``, ``sve_order``,
``tasks`` (``sve``, ``strut``, ``robot`` from 1, ``direction`` +1/-1, site in m
(structure frame), planned times in s), ``assembly_time_s`` (s, the sequencer's time
model: what it optimised), ``predicted_makespan_s`` (s, the execution model's prediction
of the mission: :class:`~truss_assembly.core.sequencing.execution.ExecutionModel` of the
cell's planners and coordinator -- planner-surrogate flight times, turnaround, make-room
moves) and ``make_room_moves``, ``runtime_s``, ``iterations``, ``best_iteration``,
``evaluations``, ``optimal_orders``, and the cell it ran for: ``config``, ``truss``,
``robots`` (ids), ``sites``, ``transfer_costs``, ``strategy`` (``coordination.strategy``:
the time model, the solver's objective and the execution model all follow it),
``plume_length_m``, ``plume_half_angle_rad``;
and the access judgement: ``inaccessible_sites`` (in or out), ``inaccessible_on_arrival``,
``inaccessible`` (``position`` in the order, ``strut``, ``robot``, ``clearance_m``,
``hold_clearance_m``, ``corridor_in_m``, ``corridor_out_m``).
"""

from __future__ import annotations

import json
import math

import numpy as np

from truss_assembly.core.access import AccessSites, sequence_access
from truss_assembly.core.cell_config import (
    execution_model,
    fleet_of_cell,
    sequencer_options,
    sequencer_settings,
)
from truss_assembly.core.config import default_config_path, load_cell_config
from truss_assembly.core.errors import UserError
from truss_assembly.core.sequencing import SOLVERS, Sequencer
from truss_assembly.core.truss import load_truss


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("sequence", help="plan the SVE / strut / robot sequence",
                              description=__doc__.splitlines()[0])
    p.add_argument("truss", help="truss YAML file (config/trusses/*.yaml)")
    p.add_argument("--config", help="cell config (default: config/cell.yaml)")
    p.add_argument("--seed", type=int, help="seed of the solver's numpy Generator "
                   "(default: sequencer aco.seed of the config)")
    p.add_argument("--solver", choices=SOLVERS, help="default: sequencer.solver of the config")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=handler)


def _number(x: float):
    return float(x) if math.isfinite(x) else None


def inaccessible_entries(report: AccessSites, options, tasks) -> list[dict]:
    """The inaccessible positions of ``report`` (in or out) as JSON entries."""
    out = []
    for i in report.inaccessible(options, departure=True).tolist():
        k = int(report.order[i])
        out.append({"position": i, "strut": int(tasks[i].strut_id),
                    "robot": int(tasks[i].robot_id),
                    "clearance_m": _number(report.clearance_m[k]),
                    "hold_clearance_m": _number(report.hold_clearance_m[k]),
                    "corridor_in_m": _number(report.corridor_width_m[k]),
                    "corridor_out_m": _number(report.departure_width_m[k])})
    return out


def handler(args) -> int:
    cfg = load_cell_config(args.config or default_config_path())
    opts = sequencer_options(cfg)
    settings = sequencer_settings(cfg)
    if settings.transfer_costs != "distance":
        raise UserError(cfg.path, "sequencer.transfer_costs",
                        f"{settings.transfer_costs!r} needs the planner nodes (truss-cell "
                        "run); truss-cell sequence takes distance")
    strategy = opts.strategy                  # coordination.strategy (sequencer_options)
    fleet = fleet_of_cell(cfg)
    truss = load_truss(args.truss)
    solver = args.solver or settings.solver
    seed = args.seed if args.seed is not None else settings.seed
    access = settings.access
    origin = cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0], kind=list)
    model = execution_model(cfg)
    starts = {int(r): p for r, p in zip(fleet.ids, fleet.start_xyz)}
    try:
        res = Sequencer(opts).solve(truss, fleet, solver=solver,
                                    rng=np.random.default_rng(seed), seed=seed,
                                    sites=settings.sites, access=access,
                                    tie_break=model.makespan_key(starts, origin,
                                                                 truss=truss))
    except ValueError as exc:
        raise UserError(args.truss, "solver", str(exc)) from None
    predicted = model.predict(res.tasks, starts, origin, truss=truss)
    report = sequence_access(truss, res.tasks, access)
    bad = inaccessible_entries(report, access, res.tasks)
    on_arrival = len(report.inaccessible(access))
    if args.json:
        print(json.dumps({
            **res.to_json(), "predicted_makespan_s": predicted.makespan_s,
            "make_room_moves": predicted.make_room_moves,
            "config": str(cfg.path), "truss": truss.name,
            "robots": [int(r) for r in fleet.ids], "sites": settings.sites,
            "transfer_costs": settings.transfer_costs, "strategy": strategy,
            "plume_length_m": access.plume_length_m,
            "plume_half_angle_rad": access.plume_half_angle_rad,
            "inaccessible_sites": len(bad), "inaccessible_on_arrival": on_arrival,
            "inaccessible": bad}))
        return 0
    print(f"{truss.name}: {solver} (seed {seed}), {truss.n_sves} SVEs, {truss.n_struts} "
          f"struts, {len(fleet)} robots, {settings.sites} sites")
    print("SVE dir  (strut, robot) in execution order")
    print(res.table())
    print(f"assembly time: {res.assembly_time_s:.1f} s   iterations: "
          f"{res.iterations} (best at {res.best_iteration})   evaluations: "
          f"{res.evaluations}   runtime: {res.runtime_s:.3f} s")
    print(f"predicted makespan (planner surrogate, coordinator's rules): "
          f"{predicted.makespan_s:.1f} s, {predicted.make_room_moves} make-room moves")
    print(f"sites without plume-free access ({access.plume_length_m:g} m cone): "
          f"{len(bad)} in or out, {on_arrival} on arrival, of {len(res.tasks)}")
    if res.optimal_orders:
        print(f"optimal SVE orders ({len(res.optimal_orders)}):")
        for o in res.optimal_orders:
            print("  " + " ".join(o))
    return 0
