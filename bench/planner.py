"""Benchmark of the impulsive motion planner (paper §4) -- prints Markdown tables.

    python bench/planner.py [--quick] [--seed N] [--transfers N] [--repeat N]

1. Table 6 re-run: ``config/scenarios/paper_fig2.yaml`` (three robots around a static
   sphere, 200 first + 200 second milestones each): flight time, Delta V, J per robot,
   next to the paper's numbers.
2. Table 7 re-run: the same scenario for dt in {0.05, 0.1, 0.5, 1, 2} s: feasible counts
   per robot and the solution time of all three robots, next to the paper's, with the
   speed-up ratio (paper time / ours); median and best of ``--repeat`` identical runs
   (the rows take turns, so each row's runs spread over the table's whole time).
3. Cell transfers: seeded transfers of three robots between strut sites of a growing
   10-node/24-strut truss (installed struts as capsules, a 3 m target body as a sphere,
   the other robots' committed plans as moving keep-outs), with the planner settings of
   config/cell.yaml: median and p95 planning time and median Delta V / LP bound after
   refinement.

Units: s, m/s; Delta V = sum |dv|_1 (the measure of J, eq. 15). Timings are wall time on
one core of whatever machine runs this (printed); they are noisy on a shared machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")          # one core, as the goals are stated

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.commands.plan import (  # noqa: E402
    load_scenario,
    plan_scenario,
)
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.dynamics import Orbit  # noqa: E402
from truss_assembly.core.geometry import KeepOuts, MovingSphere  # noqa: E402
from truss_assembly.core.planning import Planner, PlannerOptions  # noqa: E402
from truss_assembly.machine import cpu_name, keep_freed_memory  # noqa: E402

PAPER_T6 = [(193.7, 0.7916, 0.32929), (228.8, 0.33124, 0.33124), (195.4, 0.39134, 0.72352)]
PAPER_T7 = {0.05: (546, (221, 350, 323), 342), 0.1: (437, (238, 241, 272), 161),
            0.5: (353, (143, 172, 165), 32), 1.0: (341, (79, 95, 172), 19),
            2.0: (337, (34, 73, 130), 12)}
SCENARIO = ROOT / "config" / "scenarios" / "paper_fig2.yaml"


def machine(malloc_tuned: bool) -> str:
    return (f"{cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, freed memory kept in the heap: "
            f"{'yes' if malloc_tuned else 'no (glibc default)'}")


def table6(seed: int) -> None:
    sc = load_scenario(SCENARIO)
    res = plan_scenario(sc, seed=seed)
    print("### Table 6 re-run: costs of three feasible trajectories\n")
    print(f"Scenario `{SCENARIO.relative_to(ROOT)}`, seed {seed}, dt = {sc.options.dt_s} s, "
          f"k = {sc.options.k_weight} (m/s)/s. The paper's J column is not "
          "dV + kT for any single k (row 2 has J = dV); it is shown as printed.\n")
    print("| robot | paper T (s) | paper dV (m/s) | paper J | T (s) | dV (m/s) | J | "
          "LP floor at T (m/s) | dV before refinement | impulses | feasible |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (name, _, _), r, p in zip(sc.robots, res, PAPER_T6):
        if r.success:
            print(f"| {name} | {p[0]} | {p[1]} | {p[2]} | {r.flight_time_s:.1f} | "
                  f"{r.delta_v:.4f} | {r.cost_j:.4f} | {r.lower_bound_delta_v:.4f} | "
                  f"{r.unrefined_delta_v:.4f} | {len(r.impulse_times)} | {r.feasible_count} |")
        else:
            print(f"| {name} | {p[0]} | {p[1]} | {p[2]} | failed: {r.reason} | | | | | | |")
    print()


_PROBE_A = np.linspace(0.0, 1.0, 64)


def machine_probe() -> float:
    """Wall time (s) of a fixed reference workload of the kind a planning row is made of
    (an interpreter loop and small-array numpy calls, one core). Timed beside each Table 7
    run: on a shared machine its spread shows how fast the core ran at the time, apart
    from the planner's own variation."""
    t = time.perf_counter()
    s = 0
    for i in range(60_000):
        s += i * i
    a = _PROBE_A
    for _ in range(600):
        b = np.minimum(a * 2.0 + 1.0, 2.5)
        b.max()
    return time.perf_counter() - t


def table7(seed: int, dts, repeat: int = 7) -> None:
    sc = load_scenario(SCENARIO)
    n = max(1, repeat)
    print("### Table 7 re-run: different simulation steps\n")
    print("Each row plans all three robots (200 first + 200 second milestones each, "
          "every milestone tested for a goal connection, then refinement). "
          "'feasible' = milestones with a feasible goal connection (the paper's "
          "'feasible results'). Ratio = paper solution time / ours (wall clock; "
          "CPU = this process's CPU time, one BLAS thread). Each row is planned "
          f"{n} times (same seed, same plans), the rows taking turns so that every row's "
          "runs spread over the whole table's time; 'median' is typical of the shared "
          "machine's load at the time, 'best' the fastest run -- the code's speed with "
          "the least interference from other jobs (timeit's convention). 'search' = the "
          "tree search alone (Tables 1-4, median wall clock, the part the paper's "
          "solution time measures; the rest is our LP floor, refinement and checks).\n")
    print("| dt (s) | paper t (s) | paper feasible | paper time (s) | feasible | "
          "time, 3 robots (s), median | best (s) | CPU (s), median | search (s) | "
          "per robot (s) | ratio (median) | ratio (best) | ratio (CPU) | ratio (search) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    runs = {dt: ([], [], []) for dt in dts}
    feasible = {}
    probes = []
    for _ in range(n):
        for dt in dts:
            probes.append(machine_probe())
            o = sc.options.replace(dt_s=dt, time_budget_s=600.0)
            walls, cpus, searches = runs[dt]
            t = time.perf_counter()
            c0 = time.process_time()
            res = plan_scenario(sc, seed=seed, options=o)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c0)
            searches.append(sum(r.search_time_s for r in res))
            feasible[dt] = ", ".join(str(r.feasible_count) for r in res)
    for dt in dts:
        walls, cpus, searches = runs[dt]
        el, best = float(np.median(walls)), float(min(walls))
        cp, se = float(np.median(cpus)), float(np.median(searches))
        pt, pf, ps = PAPER_T7[dt]
        print(f"| {dt} | {pt} | {', '.join(map(str, pf))} | {ps} | {feasible[dt]} | "
              f"{el:.3f} | {best:.3f} | {cp:.3f} | {se:.3f} | {el / 3:.3f} | "
              f"{ps / el:.0f}x | {ps / best:.0f}x | {ps / cp:.0f}x | {ps / se:.0f}x |")
    pm, pb = 1000 * float(np.median(probes)), 1000 * float(min(probes))
    print(f"\nMachine speed during these runs: a fixed reference workload (`machine_probe`: "
          f"an interpreter loop and small numpy calls) timed before each run took {pm:.1f} ms "
          f"median, {pb:.1f} ms at best ({pm / pb:.2f}x): the median runs met a core "
          f"running at ~{100 * pb / pm:.0f} % of its best speed in these minutes.\n")


# ------------------------------------------------------------------ cell transfers
def cell_truss():
    """A 10-node, 24-strut truss (a 2x2 bay with a pyramid cap), ~4 m struts, placed
    15-25 m along-track of the target (LVLH, m). Returns nodes (10,3), struts (24,2)."""
    s = 4.0
    base = [(x, y, 0.0) for x in (0, s, 2 * s) for y in (0, s, 2 * s)]      # 9 nodes
    nodes = np.array(base + [(s, s, s * 0.9)], float)
    idx = {tuple(n): i for i, n in enumerate(map(tuple, nodes))}
    struts = set()
    for i, (x, y, _) in enumerate(nodes[:9]):
        for dx, dy in ((s, 0), (0, s)):
            j = idx.get((x + dx, y + dy, 0.0))
            if j is not None:
                struts.add((i, j))
    for i in range(9):
        struts.add((i, 9))                                  # cap to every base node
    diag = [(0, 4), (2, 4), (6, 4), (8, 4)]
    struts |= set(diag)
    struts = sorted(struts)[:24]
    nodes = nodes - nodes[:9].mean(axis=0) + np.array([0.0, 20.0, 0.0])
    return nodes, np.array(struts)


def cell_transfers(n: int, seed: int) -> None:
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    o = PlannerOptions.from_cell_config(cfg)
    orbit = Orbit(7.1e6, 0.05)
    planner = Planner(o, orbit)
    nodes, struts = cell_truss()
    centroid = nodes.mean(axis=0)
    strut_r = 0.05
    rng = np.random.default_rng(seed)
    depot = np.array([[-6.0, 5.0, 0.0], [0.0, 4.0, 0.0], [6.0, 5.0, 0.0]])
    pos = depot.copy()
    committed = [None, None, None]
    t0 = 600.0
    times, ratios, dvs, fails, feas = [], [], [], [], 0
    obstructed = []
    cpu = []
    all_struts = KeepOuts.build(capsules=[(nodes[i], nodes[j], strut_r) for i, j in struts])
    for k in range(n):
        r = k % 3
        s_idx = k % len(struts)
        a, b = nodes[struts[s_idx, 0]], nodes[struts[s_idx, 1]]
        mid = 0.5 * (a + b)
        # stand off 2 m from the strut, away from the truss centroid (and out of plane)
        away = mid - centroid
        away -= np.dot(away, b - a) / np.dot(b - a, b - a) * (b - a)
        if np.linalg.norm(away) < 1e-6:
            away = np.array([0.0, 0.0, 1.0])
        jitter = rng.normal(size=3) * 0.2
        installed = [(nodes[i], nodes[j], strut_r) for i, j in struts[:s_idx]]
        moving = []
        for q in range(3):
            if q == r:
                continue
            if committed[q] is not None:
                ts, xs = committed[q]
                moving.append(MovingSphere(ts, xs, o.robot_radius_m))
            else:
                moving.append(MovingSphere([t0], [pos[q]], o.robot_radius_m))
        ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 3.0)], capsules=installed,
                            moving=moving)
        # the work site: 2 m from the strut, away from the truss (else above/below it),
        # free of every keep-out (a site next to a parked robot is moved)
        zhat = np.array([0.0, 0.0, 1.0])
        dirs = [away, zhat, -zhat, -away] + list(rng.normal(size=(60, 3)))
        for d in dirs:
            if np.linalg.norm(d) < 1e-6:
                continue
            goal_p = mid + 2.0 * d / np.linalg.norm(d) + jitter
            late = t0 + np.linspace(0.0, o.t_max_s, 41)
            if (ko.clearance(np.broadcast_to(goal_p, (41, 3)), late).min() > 1.5
                    and all_struts.clearance(goal_p, t0) > 1.5):
                break
        start = np.concatenate([pos[r], np.zeros(3)])
        goal = np.concatenate([goal_p, np.zeros(3)])
        c0 = time.process_time()
        res = planner.plan(start, goal, t0, keepouts=ko, rng=np.random.default_rng([seed, k]))
        cpu.append(time.process_time() - c0)
        times.append(res.planning_time_s)
        if res.success:
            feas += 1
            dvs.append(res.delta_v)
            ratios.append(res.delta_v / max(res.lower_bound_delta_v, 1e-12))
            if res.n_first > 0:
                obstructed.append(ratios[-1])
            committed[r] = (res.sample_times, res.sample_states[:, :3])
            pos[r] = goal_p
        else:
            fails.append(res.reason)
        t0 += 60.0
    times = np.array(times)
    print("### Cell transfers\n")
    print(f"{n} seeded transfers (seed {seed}) of 3 robots between strut sites of a "
          "10-node/24-strut truss: installed struts as capsules, a 3 m target body, the "
          "other robots' committed plans as moving keep-outs; planner settings of "
          f"config/cell.yaml (dt = {o.dt_s} s, N_s = {o.n_flight_times}, I = "
          f"{o.n_solutions}, refinement on).\n")
    print("| metric | goal | measured |")
    print("|---|---|---|")
    print(f"| solved | - | {feas}/{n} |")
    print(f"| median planning time (ms) | <= 50 | {1e3 * np.median(times):.1f} |")
    print(f"| p95 planning time (ms) | <= 250 | {1e3 * np.percentile(times, 95):.1f} |")
    print(f"| median / p95 CPU time (ms) | - | {1e3 * np.median(cpu):.1f} / "
          f"{1e3 * np.percentile(cpu, 95):.1f} |")
    if ratios:
        print(f"| median dV / LP bound after refinement | <= 1.10 | {np.median(ratios):.3f} |")
        print(f"| p95 dV / LP bound | - | {np.percentile(ratios, 95):.3f} |")
        print(f"| median dV (m/s) | - | {np.median(dvs):.3f} |")
        print(f"| transfers needing milestones (no direct arc) | - | {len(obstructed)} |")
        if obstructed:
            print(f"| their median dV / LP bound | - | {np.median(obstructed):.3f} |")
    if fails:
        print(f"| failures | - | {', '.join(sorted(set(fails)))} |")
    print()


def lb_convergence() -> None:
    from truss_assembly.core.lower_bound import lower_bound_convergence

    orbit = Orbit(7.1e6, 0.05)
    start = np.array([0.0, -30.0, 5.0, 0.01, 0.0, 0.0])
    goal = np.array([10.0, 35.0, -5.0, 0.0, 0.0, 0.0])
    print("### LP lower bound: convergence as the impulse-time grid refines\n")
    print("Transfer [0,-30,5] m (0.01 m/s radial) -> [10,35,-5] m at rest, T = 220 s, "
          "t0 = 500 s. 'grid optimum' = least dV with impulses on the grid (achievable); "
          "'certified floor' = the dual bound valid for any impulse times.\n")
    print("| grid points | certified floor (m/s) | grid optimum (m/s) | gap |")
    print("|---|---|---|---|")
    for r in lower_bound_convergence(orbit, start, goal, 500.0, 220.0,
                                     grids=(8, 16, 32, 64, 128, 256, 512)):
        print(f"| {r.n_grid} | {r.value:.5f} | {r.grid_value:.5f} | "
              f"{(r.grid_value - r.value) / r.grid_value:.2e} |")
    print()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer rows and transfers")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--transfers", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=7,
                    help="runs per Table 7 row, rows taking turns (median and best "
                         "reported; plans are identical)")
    args = ap.parse_args(argv)
    # as the planner node runs (machine.keep_freed_memory; TRUSS_ASSEMBLY_MALLOC=default)
    print(f"Machine: {machine(keep_freed_memory())}\n")
    # warm-up (imports, caches) so the first row is not charged for them
    Planner(PlannerOptions()).plan([0, -10, 0, 0, 0, 0], [0, 10, 0, 0, 0, 0], 0.0)
    lb_convergence()
    table6(args.seed)
    table7(args.seed, [0.5, 1.0, 2.0] if args.quick else [0.05, 0.1, 0.5, 1.0, 2.0],
           repeat=1 if args.quick else args.repeat)
    cell_transfers(args.transfers or (20 if args.quick else 60), args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
