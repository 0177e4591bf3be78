"""Benchmark of the impulsive motion planner (paper §4) -- prints Markdown tables or JSON.

    python bench/planner.py [--settings paper|cell|scenario] [--json] [--quick] [--seed N]
                            [--transfers N] [--repeat N]

``--settings`` chooses the planner's *search* settings; the *problem* is always
``config/scenarios/paper_fig2.yaml`` (orbit, the 6 m sphere, three robots, Delta V_max,
plume, k, T_max = 250 s, t_edge_min; dt per Table 7 row):

* ``paper`` -- the paper's search (:func:`truss_assembly.core.planning.paper_search`):
  N_n = V (every milestone a candidate parent), N_s = 256, 200 first + 200 second
  milestones, the whole tree built (no early stop at I solutions), every milestone tested
  for a goal connection; no time budget (600 s).
* ``cell`` -- the search settings of ``config/cell.yaml`` (the cell's planner nodes):
  n_n = 12, I = 1 (stop at the first solution), 32 x_rand per round at most, T_max's
  problem value kept, a 2 s budget.
* ``scenario`` (default) -- the scenario file as written (n_n = 12 from the cell, I
  never reached, 128 x_rand per round): the tables of earlier rounds.

Sections (Markdown):

1. LP floor convergence (not settings-dependent).
2. Table 6 re-run: flight time, Delta V, J per robot next to the paper's, with T_max
   raised to 400 s so that no flight is cut by it (``t_max_binds`` says where one is).
3. Table 7 re-run: for dt in {0.05, 0.1, 0.5, 1, 2} s, feasible counts per robot and the
   three robots' times next to the paper's, with the speed-up ratio (paper time / ours;
   ``time_s`` and the ratio are for the tree searches, Tables 1-4 -- the part the paper's
   solution time measures); median and best of ``--repeat`` identical runs, the rows
   taking turns.
4. Cell transfers: seeded transfers of three robots between strut sites of a growing
   10-node/24-strut truss with the planner settings of config/cell.yaml (whatever
   ``--settings``).

``--json`` prints one object instead: ``settings``, ``machine``, ``table7`` (a list of
``{dt_s, feasible: [3 robots], time_s, paper_time_s, ratio, ...}``) and ``table6`` (per
robot ``flight_time_s``, ``delta_v_mps``, ``cost_j``, ``t_max_s``, ``t_max_binds``).

Units: s, m/s; Delta V = sum |dv|_1 (the measure of J, eq. 15). Timings are wall time on
one core of whatever machine runs this (printed, with the load average); they are noisy
on a shared machine. Tables: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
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
from truss_assembly.core.cell_config import planner_options  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.dynamics import Orbit  # noqa: E402
from truss_assembly.core.geometry import KeepOuts, SphereKeepOut  # noqa: E402
from truss_assembly.core.planning import Planner, PlannerOptions, paper_search  # noqa: E402
from truss_assembly.machine import cpu_name, keep_freed_memory  # noqa: E402

PAPER_T6 = [(193.7, 0.7916, 0.32929), (228.8, 0.33124, 0.33124), (195.4, 0.39134, 0.72352)]
PAPER_T7 = {0.05: (546, (221, 350, 323), 342), 0.1: (437, (238, 241, 272), 161),
            0.5: (353, (143, 172, 165), 32), 1.0: (341, (79, 95, 172), 19),
            2.0: (337, (34, 73, 130), 12)}
SCENARIO = ROOT / "config" / "scenarios" / "paper_fig2.yaml"
SETTINGS = ("paper", "cell", "scenario")
#: the search settings (PlannerOptions fields) that ``--settings cell`` takes from
#: config/cell.yaml; the other fields (orbit, limits, k, dt, T_max, bodies) are the problem's
SEARCH_FIELDS = ("n_flight_times", "n_second", "n_neighbors", "n_solutions",
                 "max_impulses", "max_first_milestones", "max_iterations", "time_budget_s",
                 "check_chunk", "milestone_batch", "milestone_growth", "refine",
                 "refine_impulses", "refine_rounds", "refine_sample_step_s",
                 "refine_active_m", "lower_bound_grid")
#: T_max (s) of the Table 6 re-run: above every flight the search prefers here
TABLE6_T_MAX_S = 400.0
#: what each setting's search does differently from the paper's (Table 7's caption)
DIFFERENCES = {
    "paper": "the paper's search; deviations kept: x_rand in rounds of 1, 2, 4, ... 128 "
             "(each sees the tree as it stood before its round), t_j = the t_p of least J "
             "(not the least t_p), RandomTime drawn once per milestone, then an LP "
             "refinement of the plan (not timed in 'search')",
    "cell": "n_n = 12 nearest milestones (not V), I = 1: the search stops at the first "
            "goal connection (not the whole tree), 1, 2, 4, ... 32 x_rand per round",
    "scenario": "n_n = 12 nearest milestones (not V), 1, 2, 4, ... 128 x_rand per round",
}


def machine(malloc_tuned: bool) -> str:
    return (f"{cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, freed memory kept in the heap: "
            f"{'yes' if malloc_tuned else 'no (glibc default)'}, load average "
            f"{os.getloadavg()[0]:.1f} at the start")


def search_options(settings: str, scenario) -> PlannerOptions:
    """The scenario's options with the search settings ``settings`` (module doc)."""
    options = scenario.options
    if settings == "paper":
        return paper_search(options).replace(time_budget_s=600.0)
    if settings == "cell":
        cell = planner_options(load_cell_config(ROOT / "config" / "cell.yaml"))
        return options.replace(**{f: getattr(cell, f) for f in SEARCH_FIELDS})
    if settings == "scenario":
        return options.replace(time_budget_s=600.0)
    raise ValueError(f"unknown settings {settings!r} (known: {', '.join(SETTINGS)})")


def table6(seed: int, options: PlannerOptions) -> list[dict]:
    """Table 6 rows (per robot) at ``options`` with T_max = TABLE6_T_MAX_S, dt = 1 s."""
    sc = load_scenario(SCENARIO)
    o = options.replace(t_max_s=max(options.t_max_s, TABLE6_T_MAX_S), dt_s=1.0)
    rows = []
    for (name, _, _), r, p in zip(sc.robots, plan_scenario(sc, seed=seed, options=o),
                                  PAPER_T6):
        row = {"robot": name, "success": bool(r.success), "reason": r.reason,
               "paper": {"flight_time_s": p[0], "delta_v_mps": p[1], "cost_j": p[2]},
               "t_max_s": o.t_max_s, "feasible": int(r.feasible_count)}
        if r.success:
            row.update(flight_time_s=float(r.flight_time_s), delta_v_mps=float(r.delta_v),
                       cost_j=float(r.cost_j), lower_bound_mps=float(r.lower_bound_delta_v),
                       unrefined_delta_v_mps=float(r.unrefined_delta_v),
                       impulses=len(r.impulse_times),
                       t_max_binds=bool(r.flight_time_s >= o.t_max_s - 0.5 * o.dt_s))
        rows.append(row)
    return rows


def print_table6(rows: list[dict], seed: int, settings: str) -> None:
    print("### Table 6 re-run: costs of three feasible trajectories\n")
    t_max = rows[0]["t_max_s"]
    binds = [r["robot"] for r in rows if r.get("t_max_binds")]
    print(f"Scenario `{SCENARIO.relative_to(ROOT)}`, settings `{settings}`, seed {seed}, "
          f"dt = 1 s, T_max = {t_max:g} s (raised from the scenario's 250 s so that the cap "
          f"does not choose the flight time: "
          f"{'it binds for ' + ', '.join(binds) if binds else 'no robot ends at it'}). "
          "The paper's J column is not dV + kT for any single k (row 2 has J = dV); it is "
          "shown as printed.\n")
    print("| robot | paper T (s) | paper dV (m/s) | paper J | T (s) | dV (m/s) | J | "
          "LP floor at T (m/s) | dV before refinement | impulses | feasible | T_max binds |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        p = r["paper"]
        head = f"| {r['robot']} | {p['flight_time_s']} | {p['delta_v_mps']} | {p['cost_j']} |"
        if r["success"]:
            print(f"{head} {r['flight_time_s']:.1f} | {r['delta_v_mps']:.4f} | "
                  f"{r['cost_j']:.4f} | {r['lower_bound_mps']:.4f} | "
                  f"{r['unrefined_delta_v_mps']:.4f} | {r['impulses']} | {r['feasible']} | "
                  f"{'yes' if r['t_max_binds'] else 'no'} |")
        else:
            print(f"{head} failed: {r['reason']} | | | | | | | |")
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


def table7(seed: int, dts, options: PlannerOptions, repeat: int = 7) -> dict:
    """Table 7 rows at ``options`` for each dt: every row planned ``repeat`` times (same
    seed, same plans), the rows taking turns; times of the median and best run."""
    sc = load_scenario(SCENARIO)
    n = max(1, repeat)
    runs = {dt: ([], [], []) for dt in dts}
    feasible = {}
    probes = []
    for _ in range(n):
        for dt in dts:
            probes.append(machine_probe())
            o = options.replace(dt_s=dt)
            walls, cpus, searches = runs[dt]
            t = time.perf_counter()
            c0 = time.process_time()
            res = plan_scenario(sc, seed=seed, options=o)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c0)
            searches.append(sum(r.search_time_s for r in res))
            feasible[dt] = [int(r.feasible_count) for r in res]
    rows = []
    for dt in dts:
        walls, cpus, searches = runs[dt]
        pt, pf, ps = PAPER_T7[dt]
        search, search_best = float(np.median(searches)), float(min(searches))
        plan, plan_best = float(np.median(walls)), float(min(walls))
        rows.append({"dt_s": dt, "feasible": feasible[dt], "time_s": search,
                     "paper_time_s": ps, "ratio": ps / search,
                     "best_time_s": search_best, "ratio_best": ps / search_best,
                     "plan_time_s": plan, "plan_best_s": plan_best,
                     "plan_cpu_s": float(np.median(cpus)), "ratio_plan": ps / plan,
                     "paper_feasible": list(pf), "paper_t_s": pt, "runs": n})
    return {"rows": rows, "probe_ms": [1000 * float(np.median(probes)),
                                       1000 * float(min(probes))]}


def print_table7(table: dict, settings: str) -> None:
    rows = table["rows"]
    n = rows[0]["runs"]
    print("### Table 7 re-run: different simulation steps\n")
    print(f"Settings `{settings}`: {DIFFERENCES[settings]}. Each row plans all three "
          "robots (every milestone tested for a goal connection, then refinement). "
          "'feasible' = milestones with a feasible goal connection (the paper's "
          "'feasible results'). 'search' = the three tree searches (Tables 1-4, wall "
          "clock; the part the paper's solution time measures), 'plan' = the whole plans "
          "(search + LP floor, refinement and checks; CPU: this process, one BLAS thread). "
          f"Each row is planned {n} times (same seed, same plans), the rows taking turns; "
          "'median' is typical of the shared machine's load at the time, 'best' the "
          "fastest run. Ratio = paper solution time / ours.\n")
    print("| dt (s) | paper t (s) | paper feasible | paper time (s) | feasible | "
          "search, 3 robots (s), median | best (s) | ratio (search, median) | "
          "ratio (search, best) | plan (s), median | plan CPU (s) | ratio (plan) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['dt_s']} | {r['paper_t_s']} | {', '.join(map(str, r['paper_feasible']))} "
              f"| {r['paper_time_s']} | {', '.join(map(str, r['feasible']))} | "
              f"{r['time_s']:.3f} | {r['best_time_s']:.3f} | {r['ratio']:.0f}x | "
              f"{r['ratio_best']:.0f}x | {r['plan_time_s']:.3f} | {r['plan_cpu_s']:.3f} | "
              f"{r['ratio_plan']:.0f}x |")
    pm, pb = table["probe_ms"]
    low = min(r["ratio"] for r in rows)
    print(f"\nEvery row's search >= 100x faster than the paper (median): "
          f"{'yes' if low >= 100 else 'no'} (lowest {low:.0f}x). Machine speed during these "
          f"runs: a fixed reference workload (`machine_probe`: an interpreter loop and small "
          f"numpy calls) timed before each run took {pm:.1f} ms median, {pb:.1f} ms at best "
          f"({pm / pb:.2f}x); load average {os.getloadavg()[0]:.1f} at the end.\n")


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
    o = planner_options(cfg)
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
                moving.append(SphereKeepOut.along(ts, xs, o.robot_radius_m))
            else:
                moving.append(SphereKeepOut.along([t0], [pos[q]], o.robot_radius_m))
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
    from truss_assembly.core.planning.lower_bound import lower_bound_convergence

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
    ap.add_argument("--settings", choices=SETTINGS, default="scenario",
                    help="search settings: the paper's, the cell's (config/cell.yaml) or "
                         "the scenario file's (default)")
    ap.add_argument("--json", action="store_true",
                    help="print one JSON object (settings, machine, table7, table6)")
    ap.add_argument("--quick", action="store_true", help="fewer rows and transfers")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--transfers", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=7,
                    help="runs per Table 7 row, rows taking turns (median and best "
                         "reported; plans are identical)")
    args = ap.parse_args(argv)
    # as the planner node runs (machine.keep_freed_memory; TRUSS_ASSEMBLY_MALLOC=default)
    host = machine(keep_freed_memory())
    options = search_options(args.settings, load_scenario(SCENARIO))
    # warm-up (imports, caches) so the first row is not charged for them -- also a short
    # search with the chosen settings: at n_n >= 32 it loads the compiled pick (numba's
    # import and on-disk cache, ~0.5 s once per process; core/planning/pick_kernel.py)
    Planner(PlannerOptions()).plan([0, -10, 0, 0, 0, 0], [0, 10, 0, 0, 0, 0], 0.0)
    Planner(options.replace(max_first_milestones=8)).plan([0, -10, 0, 0, 0, 0],
                                                           [0, 10, 0, 0, 0, 0], 0.0)
    dts = [0.5, 1.0, 2.0] if args.quick else [0.05, 0.1, 0.5, 1.0, 2.0]
    repeat = 1 if args.quick else args.repeat
    if args.json:
        t7 = table7(args.seed, dts, options, repeat=repeat)
        print(json.dumps({"settings": args.settings, "differences": DIFFERENCES[args.settings],
                          "seed": args.seed, "machine": host,
                          "load_average_end": os.getloadavg()[0],
                          "probe_ms": t7["probe_ms"], "table7": t7["rows"],
                          "table6": table6(args.seed, options)}, indent=1))
        return 0
    print(f"Machine: {host}\n")
    lb_convergence()
    print_table6(table6(args.seed, options), args.seed, args.settings)
    print_table7(table7(args.seed, dts, options, repeat=repeat), args.settings)
    cell_transfers(args.transfers or (20 if args.quick else 60), args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
