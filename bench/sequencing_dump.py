"""Every non-timing field of 57 seeded sequencer runs, for checking that a refactor of
core/sequencing keeps the answers (docs/refactor-equivalence.md).

The runs: the paper case (config/trusses/paper_case.yaml with config/cell.yaml's robots
and time model) with every solver and several seeds, at 1.5 m and 0.75 m site standoffs;
ACO variants (ACO alone, beams 1-3, the paper's eq. 2, stagnation stop, alpha 2 without
candidate list); already-installed struts with busy robots; access-aware sites; a pairwise
(planner-style) cost; 1 and 2 robots; generated octet beams of 10, 30 and 100 SVEs (beam 1,
candidate lists); an option-cache reset mid-run; the 2 x 2 x 2 octet truss. Per run: the
SVE order, directions, every task (sites in m, times in s), assembly time, iterations,
best iteration, evaluations, history and the ants' own best, printed with repr.

Run from the repository root: ``python bench/sequencing_dump.py > OUT.txt`` on each
checkout and diff the two files (``--times``: CPU seconds per run on stderr instead).
"""
import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import truss_assembly.core.sequencing as sq  # noqa: E402
from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.lattice import octet_truss  # noqa: E402
from truss_assembly.core.sequencing import (  # noqa: E402
    AcoOptions,
    PairwiseTransferCost,
    RobotFleet,
    Sequencer,
    SequencerOptions,
)
from truss_assembly.core.truss import Truss, load_truss  # noqa: E402

# the module whose POOL_LIMIT the colony reads (the package's aco module after the split)
POOL_OWNER = getattr(sq, "aco", sq) if hasattr(getattr(sq, "aco", sq), "POOL_LIMIT") else sq


def dump(label: str, res) -> None:
    lines = [f"== {label}",
             f"solver={res.solver} seed={res.seed} order={res.sve_order}",
             f"T={res.assembly_time_s!r} it={res.iterations} best_it={res.best_iteration} "
             f"evals={res.evaluations} ants_best={res.ants_best_s!r}",
             f"directions={sorted(res.directions.items())}",
             f"optimal={res.optimal_orders}",
             f"history={[repr(h) for h in res.history]}"]
    for t in res.tasks:
        lines.append(f"  {t.sve_id} {t.strut_id} {t.robot_id} {t.direction} {t.site!r} "
                     f"{t.planned_transfer_start_s!r} {t.planned_transfer_s!r} "
                     f"{t.planned_start_s!r} {t.install_s!r}")
    print("\n".join(lines), flush=True)


def at_standoff(path: Path, standoff_m: float) -> Truss:
    d = yaml.safe_load(path.read_text())
    d["site_standoff_m"] = standoff_m
    return Truss.from_dict(d, f"{path.stem}@{standoff_m}m")


def beam_fleet(truss: Truss) -> RobotFleet:
    """Three robots 3 m beyond the middle of three faces of a generated beam."""
    centre, span = truss.nodes.mean(axis=0), np.ptp(truss.nodes, axis=0)
    return RobotFleet.at(centre + np.array([[-span[0], 0, 0], [0, -span[1], 0],
                                            [0, span[1], 0]]) * 0.5
                         + [[-3, 0, 0], [0, -3, 0], [0, 3, 0]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--times", action="store_true", help="CPU s per run on stderr")
    times = ap.parse_args().times

    def run(label, sequencer, *args, **kw):
        c0 = time.process_time()
        res = sequencer.solve(*args, **kw)
        if times:
            print(f"{label}: {time.process_time() - c0:.3f}", file=sys.stderr, flush=True)
        dump(label, res)

    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    opts = sequencer_options(cfg)
    fleet = fleet_of_cell(cfg)
    paper_path = ROOT / "config" / "trusses" / "paper_case.yaml"
    paper, paper075 = load_truss(paper_path), at_standoff(paper_path, 0.75)
    cell = Sequencer(opts)
    for seed in range(5):
        run(f"paper aco seed {seed}", cell, paper, fleet, solver="aco", seed=seed)
    for seed in range(3):
        run(f"paper random seed {seed}", cell, paper, fleet, solver="random", seed=seed)
    run("paper greedy", cell, paper, fleet, solver="greedy")
    run("paper exact", cell, paper, fleet, solver="exact")
    for seed in range(2):
        run(f"paper075 aco seed {seed}", cell, paper075, fleet, solver="aco", seed=seed)
    run("paper075 exact", cell, paper075, fleet, solver="exact")
    run("paper075 greedy", cell, paper075, fleet, solver="greedy")

    variants = {
        "alone": dict(local_search_ants=0),
        "beam1": dict(lower_level_labels=1),
        "beam3": dict(lower_level_labels=3),
        "paper_eq2": dict(time_beta=0.0, elitist_weight=0.0, seed_with_greedy=False),
        "stagnation": dict(stagnation_iterations=10),
        "alpha2_nocand": dict(alpha=2.0, candidates=0, local_search_ants=3),
    }
    for name, changes in variants.items():
        variant = Sequencer(replace(opts, aco=replace(opts.aco, **changes)))
        for seed in (0, 1):
            run(f"paper {name} seed {seed}", variant, paper, fleet, solver="aco", seed=seed)

    # already-installed struts, robots busy at the start
    installed = [int(x) for x in paper.strut_ids[:5]]
    busy = RobotFleet.at(fleet.start_xyz, ids=fleet.ids, free_at_s=[0.0, 40.0, 95.0])
    for solver in ("aco", "greedy", "exact", "random"):
        run(f"paper assembled {solver}", cell, paper, busy, solver=solver, seed=3,
            assembled=installed)
    for solver in ("aco", "greedy", "exact"):              # access-aware sites
        run(f"paper access {solver}", cell, paper, fleet, solver=solver, seed=4,
            sites="access")

    def planner_like(robot_id, from_site, to_site, sites):
        distance = np.linalg.norm(sites.xyz[to_site] - sites.xyz[from_site])
        return 7.0 + 1.3 * distance / opts.time.robot_speed_mps + robot_id

    for solver in ("aco", "exact"):                         # a pairwise cost
        run(f"paper pairwise {solver}", cell, paper, fleet, solver=solver, seed=5,
            cost=PairwiseTransferCost(planner_like))
    for n_robots in (1, 2):                                 # fewer robots than crews
        few = RobotFleet.at(fleet.start_xyz[:n_robots])
        for solver in ("aco", "greedy", "exact"):
            run(f"paper {n_robots} robots {solver}", cell, paper, few, solver=solver, seed=6)

    # generated beams: beam 1 (no snapshots), candidate lists
    for length, iterations in ((1, 100), (3, 10), (10, 4)):
        beam = octet_truss(1, 1, length)
        short = Sequencer(replace(opts, aco=replace(opts.aco, iterations=iterations)))
        for solver in ("aco", "greedy", "random"):
            run(f"octet {length} {solver}", short, beam, beam_fleet(beam), solver=solver,
                seed=1)
        if length == 1:
            run(f"octet {length} exact", short, beam, beam_fleet(beam), solver="exact")

    # the option cache dropped mid-run (memory bound of large trusses)
    beam = octet_truss(1, 1, 3)
    around = RobotFleet.at([[-6.0, 0, 0], [0, -6.0, 3], [0, 6.0, 3]])
    default = Sequencer(SequencerOptions(aco=AcoOptions(iterations=3)))
    run("octet3 default aco", default, beam, around, solver="aco", seed=2)
    limit = POOL_OWNER.POOL_LIMIT
    POOL_OWNER.POOL_LIMIT = 1500
    try:
        run("octet3 default aco pool reset", default, beam, around, solver="aco", seed=2)
    finally:
        POOL_OWNER.POOL_LIMIT = limit

    big = load_truss(ROOT / "config" / "trusses" / "octet_2x2x2_4m.yaml")
    centre = big.nodes.mean(axis=0)
    outside = RobotFleet.at(centre + np.array([[-9.0, 0, 0], [0, -9.0, 0], [0, 9.0, 0]]))
    short = Sequencer(replace(opts, aco=replace(opts.aco, iterations=5)))
    for solver in ("aco", "greedy", "random"):
        run(f"octet_2x2x2 {solver}", short, big, outside, solver=solver, seed=7)
    run("octet_2x2x2 aco access", short, big, outside, solver="aco", seed=7, sites="access")


if __name__ == "__main__":
    main()
