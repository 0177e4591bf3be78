"""Digest of every non-timing output of seeded plans and of the trees their searches
grow, for checking that a speed-up of core/planning keeps the answers bit for bit
(docs/refactor-equivalence.md, docs/benchmarks.md: paper-settings speed-ups).

    python bench/plan_digest.py [--quick] > OUT.txt      # on each checkout, then diff

Plans (the problem is always ``config/scenarios/paper_fig2.yaml``, three robots per row):
the paper's search settings (``bench/planner.py --settings paper``) at dt 0.05, 0.1, 0.5,
1, 2 s (seed 1: the Table 7 rows), seeds 2-3 at dt 1 and 2 s, T_max = 400 s at dt 1 s
(Table 6), N_n = 50 and one x_rand per round at dt 2 s; the scenario's settings (n_n =
12) at dt 0.5, 1, 2 s; the cell's (config/cell.yaml) at dt 1 and 2 s; and 8 requests
with a strut, a moving robot and a 20 m plume (paper settings with 60 first milestones,
dt 0.5 and 1 s; n_n = 12, check_chunk 1 and 8). ``--quick``: the paper's rows at dt 1
and 2 s (seed 1) only.

Per plan one line: success, reason, feasible count, first/second milestones,
iterations, refinement steps, the repr of dV, unrefined dV, J, LP floor, flight time,
clearance, a SHA-256 of the impulse times, impulses, sample times and states, and two
hashes of the tree (structure: parents, grid indices, arc steps, kinds, depths and the
solutions' nodes and flight steps; floats: positions, velocities, cost-to-come, burns and
the solutions' burns and J). The last line is the SHA-256 of all lines. Units: s, m, m/s.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.commands.plan import load_scenario, plan_scenario  # noqa: E402
from truss_assembly.core.cell_config import planner_options  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.geometry import KeepOuts, SphereKeepOut  # noqa: E402
from truss_assembly.core.planning import Planner, PlannerOptions, paper_search  # noqa: E402
from truss_assembly.core.planning import search as plan_search  # noqa: E402

SCENARIO = ROOT / "config" / "scenarios" / "paper_fig2.yaml"
_TREES: list[str] = []


def _sha(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _record_tree(search) -> None:
    t, n = search.tree, search.tree.size
    sols = search.solutions
    structure = _sha(t.parent[:n], t.grid_index[:n], t.arc_steps[:n], t.kind[:n],
                     t.depth[:n], np.array([s.node for s in sols], int),
                     np.array([s.flight_steps for s in sols], int))
    floats = _sha(t.pos[:n], t.vel[:n], t.cost[:n], t.burn[:n],
                  np.array([s.dv_depart for s in sols], float).reshape(-1, 3),
                  np.array([s.dv_final for s in sols], float).reshape(-1, 3),
                  np.array([s.cost_j for s in sols], float))
    _TREES.append(f"tree {n} {structure} {floats}")


def _install_hook() -> None:
    real = plan_search.TreeSearch.build_tree

    def build_tree(self):
        try:
            return real(self)
        finally:
            _record_tree(self)

    plan_search.TreeSearch.build_tree = build_tree


def _line(label: str, r) -> str:
    tree = _TREES.pop(0) if _TREES else "tree -"
    _TREES.clear()
    plan = _sha(np.asarray(r.impulse_times, float), np.asarray(r.impulse_dvs, float),
                np.asarray(r.sample_times, float), np.asarray(r.sample_states, float))
    return (f"{label}: {r.success} {r.reason!r} feasible={r.feasible_count} "
            f"first={r.n_first} second={r.n_second} it={r.iterations} "
            f"refine={r.refine_steps} dv={r.delta_v!r} dv0={r.unrefined_delta_v!r} "
            f"J={r.cost_j!r} floor={r.lower_bound_delta_v!r} T={r.flight_time_s!r} "
            f"clear={r.min_clearance_m!r} plan={plan} {tree}")


def _rows(label: str, options: PlannerOptions, seed: int) -> list[str]:
    sc = load_scenario(SCENARIO)
    out = []
    planner_results = []

    # plan_scenario plans the robots in order; a tree per plan is recorded by the hook
    real_plan = Planner.plan

    def plan(self, *a, **k):
        r = real_plan(self, *a, **k)
        planner_results.append(_line(f"{label} robot{len(planner_results) + 1}", r))
        return r

    Planner.plan = plan
    try:
        plan_scenario(sc, seed=seed, options=options)
    finally:
        Planner.plan = real_plan
    out.extend(planner_results)
    return out


def _crowded(label: str, options: PlannerOptions, seeds) -> list[str]:
    ko = KeepOuts.build(
        spheres=[((0.0, 0.0, 0.0), 6.0)],
        capsules=[((-6.0, 9.0, -2.0), (6.0, 9.0, 2.0), 0.05)],
        moving=[SphereKeepOut.along([600.0, 850.0], [[10.0, -12.0, 0.0], [-10.0, 12.0, 0.0]],
                                    0.5)])
    out = []
    for seed in seeds:
        r = Planner(options).plan([-4.0, -18, 0, 0, 0, 0], [4.0, 18, 0, 0, 0, 0], 600.0,
                                  keepouts=ko, rng=np.random.default_rng(seed))
        out.append(_line(f"{label} seed{seed}", r))
    return out


def cases(quick: bool):
    sc = load_scenario(SCENARIO)
    paper = paper_search(sc.options).replace(time_budget_s=600.0)
    if quick:
        for dt in (1.0, 2.0):
            yield f"paper dt{dt} s1", paper.replace(dt_s=dt), 1
        return
    for dt in (0.05, 0.1, 0.5, 1.0, 2.0):
        yield f"paper dt{dt} s1", paper.replace(dt_s=dt), 1
    for dt in (1.0, 2.0):
        for seed in (2, 3):
            yield f"paper dt{dt} s{seed}", paper.replace(dt_s=dt), seed
    yield "paper T400 dt1.0 s1", paper.replace(dt_s=1.0, t_max_s=400.0), 1
    yield "paper nn50 dt2.0 s1", paper.replace(dt_s=2.0, n_neighbors=50), 1
    yield "paper batch1 dt2.0 s1", paper.replace(dt_s=2.0, milestone_batch=1), 1
    scenario = sc.options.replace(time_budget_s=600.0)
    for dt in (0.5, 1.0, 2.0):
        yield f"scenario dt{dt} s1", scenario.replace(dt_s=dt), 1
    cell = planner_options(load_cell_config(ROOT / "config" / "cell.yaml"))
    fields = ("n_flight_times", "n_second", "n_neighbors", "n_solutions", "max_impulses",
              "max_first_milestones", "max_iterations", "check_chunk", "milestone_batch",
              "milestone_growth")
    cell_search = sc.options.replace(time_budget_s=600.0,
                                     **{f: getattr(cell, f) for f in fields})
    for dt in (1.0, 2.0):
        yield f"cell dt{dt} s1", cell_search.replace(dt_s=dt), 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="paper rows at dt 1 and 2 s only")
    args = ap.parse_args(argv)
    _install_hook()
    lines = []
    for label, options, seed in cases(args.quick):
        for line in _rows(label, options, seed):
            print(line, flush=True)
            lines.append(line)
    if not args.quick:
        crowded = paper_search(PlannerOptions(t_max_s=250.0, time_budget_s=600.0)).replace(
            max_first_milestones=60, milestone_batch=16, plume_length_m=20.0)
        near = PlannerOptions(t_max_s=250.0, time_budget_s=600.0, plume_length_m=20.0)
        extra = (_crowded("crowded paper dt0.5", crowded.replace(dt_s=0.5), (3, 4))
                 + _crowded("crowded paper dt1.0", crowded.replace(dt_s=1.0), (3, 4))
                 + _crowded("crowded nn12 chunk1", near.replace(dt_s=1.0), (3, 4))
                 + _crowded("crowded nn12 chunk8", near.replace(dt_s=1.0, check_chunk=8),
                            (3, 4)))
        for line in extra:
            print(line, flush=True)
            lines.append(line)
    print("digest", hashlib.sha256("\n".join(lines).encode()).hexdigest())
    return 0


if __name__ == "__main__":
    sys.exit(main())
