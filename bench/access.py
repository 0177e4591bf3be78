"""Access diagnostic: can a robot reach each strut's install site when it is installed?

    python bench/access.py [--config config/cell_scale.yaml] [--execute] [--quick]

Sequences the cell's truss as the sequencer node and ``run_cell`` do
(:func:`~truss_assembly.core.cell_run.prepare_cell` + ``cell_sequence``: the cell's
solver, seed, site policy, access options and tie-break; ``--aco-access on|off``
overrides ``aco.access_aware``), prints the sequencing wall and CPU time and peak memory,
then, for the static sites (:meth:`Truss.strut_sites`) and for the access-aware sites
(:func:`truss_assembly.core.access.access_sites`) along the same strut order, prints per
strut the clearance of its site from the struts installed before it (m, from the nearest
strut axis) and whether a straight corridor of half-width ``corridor_m`` (whose exhaust
cone misses the struts in place) leads from it to open space, on arrival and while held
and leaving; "incl. hold + departure" of the access-aware row is the count of sites
without plume-free access in the sequencer's order. With ``--execute`` the mission also runs
in-process (:class:`~truss_assembly.core.coordination.CellExecutor` with the core
planner, the coordinator's decisions without ROS) and prints how far it gets.
Frame: structure frame (= LVLH axes), m; times s.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.access import AccessOptions, access_report, access_sites  # noqa: E402
from truss_assembly.core.cell_config import (  # noqa: E402
    coordination_options,
    planner_options,
    robot_spec,
)
from truss_assembly.core.cell_run import cell_sequence, prepare_cell  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402


def machine() -> str:
    """The machine line: CPU model, logical CPUs, Python, load average (1 min)."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{name}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, "
            f"load average {os.getloadavg()[0]:.1f}")


def row(label: str, rep, opts: AccessOptions) -> str:
    o = rep.order
    return (f"| {label} | {len(o)} | {len(rep.inaccessible(opts))} | "
            f"{len(rep.inaccessible(opts, departure=True))} | "
            f"{np.min(rep.clearance_m[o][1:]):.2f} | {np.min(rep.hold_clearance_m[o]):.2f} | "
            f"{np.min(rep.corridor_width_m[o]):.2f} | {np.min(rep.departure_width_m[o]):.2f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell_scale.yaml")
    ap.add_argument("--solver", default=None, help="override sequencer.solver")
    ap.add_argument("--aco-access", choices=("config", "on", "off"), default="config",
                    help="override aco.access_aware (access judged while ordering)")
    ap.add_argument("--sites", default="access", choices=("static", "access"),
                    help="sites the in-process run (--execute) uses")
    ap.add_argument("--execute", action="store_true")
    ap.add_argument("--sequence-cache", type=Path, default=None,
                    help="pickle of the sequence: read if it exists, else written")
    ap.add_argument("--clearance", type=float, default=AccessOptions.clearance_m,
                    help="m, site clearance needed from installed strut axes")
    ap.add_argument("--corridor", type=float, default=AccessOptions.corridor_m,
                    help="m, corridor half-width needed")
    ap.add_argument("--no-plume", action="store_true",
                    help="judge corridors by the robot body only (not the exhaust cone)")
    ap.add_argument("--limit", type=int, default=0, help="execute only the first N tasks")
    args = ap.parse_args(argv)
    cfg = load_cell_config(args.config)
    setup = prepare_cell(cfg)
    opts = setup.sequencer_options
    if args.aco_access != "config":
        opts = dataclasses.replace(opts, aco=dataclasses.replace(
            opts.aco, access_aware=args.aco_access == "on"))
    setup = dataclasses.replace(setup, sequencer_options=opts,
                                solver=args.solver or setup.solver)
    truss, fleet = setup.truss, setup.fleet
    t0, c0 = time.perf_counter(), time.process_time()
    if args.sequence_cache and args.sequence_cache.exists():
        res = pickle.loads(args.sequence_cache.read_bytes())
    else:
        res = cell_sequence(setup)
        if args.sequence_cache:
            args.sequence_cache.write_bytes(pickle.dumps(res))
    t_seq, c_seq = time.perf_counter() - t0, time.process_time() - c0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(machine())
    print(f"sequence: solver {setup.solver}, seed {setup.sequencer_seed}, sites "
          f"{setup.sites}, aco.access_aware {opts.aco.access_aware} (stride "
          f"{opts.aco.access_stride}), ants {opts.aco.ants} x iterations "
          f"{opts.aco.iterations}: {t_seq:.1f} s wall, {c_seq:.1f} s CPU, peak RSS "
          f"{peak_mb:.0f} MB; assembly time {res.assembly_time_s:.1f} s; sites without "
          f"access by the colony's judge: {res.access_dead_sites} (-1: not judged)")
    order = [truss.strut_index(t.strut_id) for t in res.tasks]
    # the cell's access options with the robots' cone, as the sequencer reads them
    robot = robot_spec(cfg)
    aopts = dataclasses.replace(
        setup.access_options, clearance_m=args.clearance, corridor_m=args.corridor,
        plume_length_m=0.0 if args.no_plume else robot.plume_length_m,
        plume_half_angle_rad=robot.plume_half_angle_rad)
    robots = [t.robot_id for t in res.tasks]
    t0 = time.perf_counter()
    static = access_report(truss, order, truss.strut_sites(), aopts, robots=robots)
    t_rep = time.perf_counter() - t0
    t0 = time.perf_counter()
    acc = access_sites(truss, order, aopts, robots=robots)
    t_acc = time.perf_counter() - t0
    print(f"{truss.name}: {truss.n_struts} struts, {truss.n_sves} SVEs, {len(fleet)} robots; "
          f"sequence ({setup.solver}) {t_seq:.1f} s, report {t_rep:.1f} s, access sites "
          f"{t_acc:.1f} s; needed: clearance {aopts.clearance_m} m from strut axes, "
          f"corridor half-width {aopts.corridor_m} m\n")
    print("| sites | struts | inaccessible on arrival | incl. hold + departure | "
          "min clearance m | min hold clearance m | min corridor m | min departure "
          "corridor m |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    print(row("static (Truss.strut_sites)", static, aopts))
    print(row("access-aware (access_sites)", acc, aopts))
    for label, rep in (("static", static), ("access", acc)):
        bad = rep.inaccessible(aopts, departure=True)
        if len(bad):
            print(f"\n{label}, inaccessible (position in order: strut id, robot, clearance, "
                  "corridor in / out m): " + ", ".join(
                      f"{i}: {int(truss.strut_ids[rep.order[i]])} r{robots[i]} "
                      f"{rep.clearance_m[rep.order[i]]:.2f} "
                      f"{rep.corridor_width_m[rep.order[i]]:.2f}/"
                      f"{rep.departure_width_m[rep.order[i]]:.2f}" for i in bad[:12]))
    if args.execute:
        run_inprocess(cfg, truss, res, acc.sites if args.sites == "access"
                      else np.asarray(truss.strut_sites()), args.limit)
    return 0


def run_inprocess(cfg, truss, res, sites, limit: int) -> None:
    """The mission through :class:`CellExecutor` with the core planner (no ROS), the
    cell's planner and coordination options; prints how many struts got installed."""

    from truss_assembly.core.cell_run import (
        depots_from_config,
        mission_tasks,
        static_keep_outs_from_config,
    )
    from truss_assembly.core.coordination import planner_plan_function
    from truss_assembly.core.inprocess import CellExecutor
    from truss_assembly.core.planning import Planner

    popts = planner_options(cfg)
    # the coordinator node's options (its parameters, one table in core)
    copts = coordination_options(cfg)
    depots = depots_from_config(cfg)
    static = static_keep_outs_from_config(cfg)
    tasks = mission_tasks(truss, res, cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0]),
                          sites=sites)
    if limit:
        tasks = tasks[:limit]
    t0 = time.perf_counter()
    ex = CellExecutor(copts, depots, planner_plan_function(Planner(popts)),
                      static_keep_outs=static)

    def progress(rec):
        k = len(ex.scheduler.records)
        if k % 10 == 0:
            print(f"  {k} tasks committed, {time.perf_counter() - t0:.0f} s", flush=True)

    m = ex.run(tasks, on_task=progress)
    if not m.success and os.environ.get("ACCESS_DEBUG"):
        _debug(ex, tasks, copts)
    print(f"\nin-process: {m.struts_assembled}/{len(tasks)} installed ({m.message}); "
          f"makespan {m.makespan_s:.0f} s, dV {m.total_delta_v_mps:.2f} m/s, min sep "
          f"{m.min_separation_m:.2f} m; {time.perf_counter() - t0:.0f} s wall")


def _debug(ex, tasks, copts) -> None:
    """Retry the failed task with larger budgets / without robot keep-outs (diagnosis)."""
    import dataclasses

    s = ex.scheduler
    task = tasks[len(s.records)]
    for label, kw, drop_robots in (("budget 6 s", dict(time_budget_s=6.0,
                                                        time_budget_max_s=12.0), False),
                                   ("no robot keep-outs", {}, True)):
        s.options = dataclasses.replace(copts, **kw)
        orig = s.robot_keep_outs
        if drop_robots:
            s.robot_keep_outs = lambda r, t: []
        snap = s.snapshot()
        try:
            s.commit_task(task, upcoming=tasks[task.index + 1:])
            print(f"debug {label}: task {task.index} commits")
        except Exception as exc:  # noqa: BLE001
            print(f"debug {label}: {str(exc)[:300]}")
        s.restore(snap)
        s.robot_keep_outs = orig


if __name__ == "__main__":
    sys.exit(main())
