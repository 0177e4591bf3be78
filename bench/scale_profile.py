"""Where the time goes as the truss grows: one cell config, in-process, under cProfile.

    python bench/scale_profile.py [--config CELL ...] [--limit N] [--out DIR]
    python bench/scale_profile.py --config config/cell.yaml \\
        --config config/cell_scale_8m.yaml --config config/cell_scale_1k.yaml --limit 120

Per config (one after the other, one process, one core): the sequencer as the sequencer
node runs it (:func:`~truss_assembly.core.cell_run.cell_sequence`: the config's solver,
``aco.seed``, ``sequencer.sites``, access options and tie-break), the access analysis of its
order (:func:`~truss_assembly.core.access.access_report`: sites without a plume-free way in
under the robots' exhaust cone), then the mission through
:class:`~truss_assembly.core.inprocess.CellExecutor` with the core planner -- the
coordinator's decisions without ROS, as ``bench/access.py --execute`` runs it -- for the
first ``--limit`` tasks (0: all). Everything runs under :mod:`cProfile` with
``time.process_time`` as its clock, so the phase figures are CPU seconds of this process
(the planner's own time budgets are wall time: on a loaded machine more of them run out).

Phases (cumulative CPU of the functions named, the tables' columns): sequencing = the
search (the ACO's ``colony``, or ``greedy`` with ``--solver greedy``) + the access-aware
sites of its order (``with_access_sites``); access report;
planning = every call of the plan function (the core planner, ``KeepOuts.build``
included); verification = ``CellScheduler.verify`` (separation, plume, clearance of each
planner answer against the committed schedule); keep-out lists = ``robot_keep_outs`` +
``struts_by`` (what every request carries); the rest of the mission loop
(``MissionRunner.run`` minus planning, verification and keep-out lists). The per-task CPU
of the first and last tenth of the executed tasks shows which costs grow along the
mission. Frame: target LVLH (x radial out, y along-track, z orbit normal); m, s.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pickle
import platform
import pstats
import sys
import time
from dataclasses import replace
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")      # one core: one BLAS thread (before numpy loads)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.access import access_report  # noqa: E402
from truss_assembly.core.cell_run import cell_sequence, mission_tasks, prepare_cell  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.coordination import (  # noqa: E402
    mission_result,
    planner_plan_function,
)
from truss_assembly.core.inprocess import CellExecutor  # noqa: E402
from truss_assembly.core.planning import Planner  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402

#: phase -> (file name ends with, function name) whose cumulative CPU it is
PHASES = {
    "aco": [("sequencing/aco.py", "colony")],
    "greedy": [("sequencing/baseline.py", "greedy")],   # (the ACO's seed ant included)
    "access_sites": [("sequencing/replay.py", "with_access_sites")],
    "access_report": [("core/access.py", "access_report")],
    "mission": [("core/mission.py", "run")],
    "planning": [("coordination/plans.py", "plan")],
    "verify": [("coordination/scheduler.py", "verify")],
    "keep_out_lists": [("coordination/scheduler.py", "robot_keep_outs"),
                       ("coordination/scheduler.py", "struts_by")],
    "min_separation": [("coordination/tracks.py", "min_separation")],
    "path_clearance": [("coordination/tracks.py", "path_clearance")],
    "plume_gaps": [("coordination/scheduler.py", "_plume_gaps")],
    "standby": [("coordination/scheduler.py", "_standby_targets"),
                ("coordination/scheduler.py", "site_clear_from")],
}


def phase_cpu(stats: pstats.Stats) -> tuple[dict[str, float], dict[str, int]]:
    """CPU s and call counts per phase of :data:`PHASES` from a profile."""
    cpu = {k: 0.0 for k in PHASES}
    calls = {k: 0 for k in PHASES}
    for (fname, _line, func), (_cc, nc, _tt, ct, _callers) in stats.stats.items():
        for phase, names in PHASES.items():
            if any(fname.endswith(f) and func == fn for f, fn in names):
                cpu[phase] += ct
                calls[phase] += nc
    return cpu, calls


class _CpuLimit(Exception):
    """The mission's CPU limit ran out (raised from the commit callback)."""


def profile_case(config: Path, limit: int, seed: int | None = None,
                 dump: Path | None = None, solver: str = "", cpu_limit_s: float = 0.0,
                 sequence_cache: Path | None = None) -> dict:
    """Sequence, analyse and execute ``config`` in-process under cProfile; the row
    (``dump``: also write the profile there, for ``python -m pstats``; ``cpu_limit_s``:
    stop the mission after the commit that passes this many CPU s of it, 0: no limit;
    ``sequence_cache``: a pickle of the sequence, read when it exists, else written)."""
    setup = prepare_cell(load_cell_config(config))
    setup = replace(setup, solver=solver or setup.solver,
                    sequencer_seed=int(seed or setup.sequencer_seed))
    truss, fleet, aopts, solver = setup.truss, setup.fleet, setup.access_options, setup.solver
    prof = cProfile.Profile(time.process_time)
    w0, c0 = time.perf_counter(), time.process_time()
    prof.enable()
    if sequence_cache is not None and sequence_cache.exists():
        res = pickle.loads(sequence_cache.read_bytes())
    else:
        res = cell_sequence(setup)          # as the sequencer node makes it (tie-break too)
        if sequence_cache is not None:
            sequence_cache.write_bytes(pickle.dumps(res))
    order = [truss.strut_index(t.strut_id) for t in res.tasks]
    robots_seq = [t.robot_id for t in res.tasks]
    rep = access_report(truss, order, np.asarray([t.site for t in res.tasks])[
        np.argsort(order)], aopts, robots=robots_seq)
    seq_wall = time.perf_counter() - w0
    print(f"  {truss.name}: sequenced ({solver}) and analysed in {seq_wall:.0f} s wall, "
          f"{time.process_time() - c0:.0f} s CPU; {len(rep.inaccessible(aopts))} sites "
          "without a plume-free way in", file=sys.stderr, flush=True)
    tasks = mission_tasks(truss, res, setup.origin_m)
    if limit:
        tasks = tasks[:limit]
    ex = CellExecutor(setup.coordination_options, setup.depots,
                      planner_plan_function(Planner(setup.planner_options)),
                      static_keep_outs=setup.static_keep_outs)
    task_cpu: list[float] = []
    t_m0, w_m0 = time.process_time(), time.perf_counter()

    def progress(_rec):
        task_cpu.append(time.process_time())
        k = len(task_cpu)
        if k % 25 == 0:
            print(f"  {truss.name}: {k}/{len(tasks)} tasks, {time.perf_counter() - w_m0:.0f} s "
                  f"wall, {task_cpu[-1] - t_m0:.0f} s CPU", file=sys.stderr, flush=True)
        if cpu_limit_s and task_cpu[-1] - t_m0 > cpu_limit_s:
            raise _CpuLimit

    stopped = False
    try:
        m = ex.run(tasks, on_task=progress)
    except _CpuLimit:
        stopped = True
        m = mission_result(ex.scheduler, len(tasks), False,
                           f"CPU limit {cpu_limit_s:g} s after {len(task_cpu)} tasks")
    prof.disable()
    wall, cpu_total = time.perf_counter() - w0, time.process_time() - c0
    if dump is not None:
        prof.dump_stats(str(dump))
    cpu, calls = phase_cpu(pstats.Stats(prof))
    steps = np.diff([t_m0] + task_cpu)
    tenth = max(1, len(steps) // 10)
    used = sorted({rec.task.robot_id for rec in ex.scheduler.records})
    return dict(
        config=str(config), truss=truss.name, struts=truss.n_struts, sves=truss.n_sves,
        robots=len(fleet), solver=solver, plume_length_m=aopts.plume_length_m,
        tasks_run=len(task_cpu) if stopped else len(tasks),
        installed=m.struts_assembled, success=bool(m.success), message=m.message,
        makespan_s=m.makespan_s, total_delta_v_mps=m.total_delta_v_mps,
        min_separation_m=m.min_separation_m, robots_used=used,
        predicted_assembly_s=float(res.assembly_time_s),
        inaccessible=int(len(rep.inaccessible(aopts))),
        inaccessible_departure=int(len(rep.inaccessible(aopts, departure=True))),
        wall_s=wall, cpu_s=cpu_total, sequencing_wall_s=seq_wall,
        mission_wall_s=time.perf_counter() - w_m0, phase_cpu_s=cpu, phase_calls=calls,
        rejected=len(ex.scheduler.rejected),
        task_cpu_first_tenth_s=float(np.mean(steps[:tenth])) if len(steps) else None,
        task_cpu_last_tenth_s=float(np.mean(steps[-tenth:])) if len(steps) else None)


def table(rows: list[dict]) -> str:
    """The growth table (Markdown)."""
    head = ("| struts | SVEs | solver | cone m | tasks run | installed | wall s | CPU s | "
            "search s | access sites s | access report s | planning s (calls) | verify s | "
            "keep-out lists s | rest of loop s | CPU/task first / last tenth s | "
            "makespan s (model) | "
            "robots used | inaccessible (in / incl. out) | outcome |")
    out = [head, "|" + " ---: |" * (head.count("|") - 2) + " --- |"]
    for r in rows:
        p, c = r["phase_cpu_s"], r["phase_calls"]
        rest = p["mission"] - p["planning"] - p["verify"] - p["keep_out_lists"]
        out.append(
            f"| {r['struts']} | {r['sves']} | {r['solver']} | {r['plume_length_m']:g} | "
            f"{r['tasks_run']} | "
            f"{r['installed']} | {r['wall_s']:.0f} | {r['cpu_s']:.0f} | "
            f"{p['aco'] or p['greedy']:.1f} | "
            f"{p['access_sites']:.1f} | {p['access_report']:.1f} | {p['planning']:.0f} "
            f"({c['planning']}) | {p['verify']:.1f} | {p['keep_out_lists']:.1f} | "
            f"{rest:.1f} | {r['task_cpu_first_tenth_s']:.2f} / "
            f"{r['task_cpu_last_tenth_s']:.2f} | {r['makespan_s']:.0f} "
            f"({r['predicted_assembly_s']:.0f}) | "
            f"{len(r['robots_used'])} | {r['inaccessible']} / "
            f"{r['inaccessible_departure']} | "
            f"{'completed' if r['success'] else 'stopped: ' + r['message'][:90]} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, action="append",
                    help="cell configs (default config/cell.yaml); repeatable")
    ap.add_argument("--limit", type=int, default=0, help="execute only the first N tasks")
    ap.add_argument("--cpu-limit", type=float, default=0.0,
                    help="CPU s of the mission after which it stops (0: none)")
    ap.add_argument("--sequence-cache", type=Path, default=None,
                    help="folder of <config>.<solver>.pickle sequences (read / written)")
    ap.add_argument("--solver", default="",
                    help="sequencer solver instead of the config's (aco, greedy, ...)")
    ap.add_argument("--out", type=Path, default=None,
                    help="write rows.json and one <truss>.prof per config here")
    args = ap.parse_args(argv)
    configs = args.config or [ROOT / "config" / "cell.yaml"]
    rows = []
    for config in configs:
        print(f"profiling {config} ...", file=sys.stderr, flush=True)
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
        dump = args.out / f"{Path(config).stem}.prof" if args.out else None
        cache = None
        if args.sequence_cache:
            args.sequence_cache.mkdir(parents=True, exist_ok=True)
            cache = args.sequence_cache / f"{Path(config).stem}.{args.solver or 'cfg'}.pickle"
        rows.append(profile_case(config, args.limit, dump=dump, solver=args.solver,
                                 cpu_limit_s=args.cpu_limit, sequence_cache=cache))
        if args.out:
            (args.out / "rows.json").write_text(json.dumps(rows, indent=1))
    print(f"Machine: {cpu_name()}, {os.cpu_count()} cores (shared), Python "
          f"{platform.python_version()}; load {os.getloadavg()[0]:.1f}; "
          f"limit {args.limit or 'none'}.\n")
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
