"""``truss-cell sequence TRUSS.yaml``: plan a mission sequence (paper section 3, Table 5).

Prints a Table-5-like table (one row per SVE: direction and (strut, robot) pairs in
execution order) and the assembly time; ``--json`` prints one JSON object instead with
``solver``, ``seed``, ``sve_order``, ``tasks`` (``sve``, ``strut``, ``robot`` from 1,
``direction`` +1/-1, site in m, planned times in s), ``assembly_time_s``, ``runtime_s``.
"""

from __future__ import annotations

import json

import numpy as np

from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options
from truss_assembly.core.config import default_config_path, load_cell_config
from truss_assembly.core.errors import UserError
from truss_assembly.core.sequencing import (
    SOLVERS,
    Sequencer,
)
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


def handler(args) -> int:
    cfg = load_cell_config(args.config or default_config_path())
    opts = sequencer_options(cfg)
    fleet = fleet_of_cell(cfg)
    truss = load_truss(args.truss)
    solver = args.solver or cfg.get("sequencer.solver", "aco", kind=str, node="sequencer")
    if solver not in SOLVERS:
        raise UserError(cfg.path, "sequencer.solver", f"unknown solver {solver!r}")
    seed = args.seed if args.seed is not None else cfg.get("aco.seed", 1, kind=int,
                                                           node="sequencer")
    try:
        res = Sequencer(opts).solve(truss, fleet, solver=solver,
                                    rng=np.random.default_rng(seed), seed=seed)
    except ValueError as exc:
        raise UserError(args.truss, "solver", str(exc)) from None
    if args.json:
        print(json.dumps(res.to_json()))
        return 0
    print(f"{truss.name}: {solver} (seed {seed}), {truss.n_sves} SVEs, {truss.n_struts} "
          f"struts, {len(fleet)} robots")
    print("SVE dir  (strut, robot) in execution order")
    print(res.table())
    print(f"assembly time: {res.assembly_time_s:.1f} s   iterations: {res.iterations} "
          f"(best at {res.best_iteration})   evaluations: {res.evaluations}   "
          f"runtime: {res.runtime_s:.3f} s")
    if res.optimal_orders:
        print(f"optimal SVE orders ({len(res.optimal_orders)}):")
        for o in res.optimal_orders:
            print("  " + " ".join(o))
    return 0
