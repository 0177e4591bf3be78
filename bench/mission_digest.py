"""Digest of a seeded in-process mission, for before/after equivalence of speed-ups.

    python bench/mission_digest.py --config config/cell.yaml [--limit N]
        [--solver S] [--sequence-cache FILE] [--out FILE]

The sequence the cell's sequencer node makes (``cell_run.cell_sequence``), then the mission through
:class:`~truss_assembly.core.inprocess.CellExecutor` with the core planner, **without
wall-clock budgets** (planner ``time_budget_s`` 10^6 s, the coordinator sends none): every
plan then ends on its iteration / milestone limits only, so the same code gives the same
answers whatever the machine's load, and two trees can be compared bit for bit. Prints
one line per planner call (request and answer hashed: start/goal states, start time,
seed, every keep-out and strut sent; success, reason, impulse times and impulses, sample
times and states, each as the SHA-256 of its bytes) and the mission's makespan, total
Delta-V, min separation and clearance, records and their times; the last line is the
SHA-256 of all of it. Frame: target LVLH (x radial out, y along-track, z orbit normal);
m, m/s, s.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import pickle
import sys
import time
from dataclasses import replace
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")      # one core: one BLAS thread (before numpy loads)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.cell_run import cell_sequence, mission_tasks, prepare_cell  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.coordination import planner_plan_function  # noqa: E402
from truss_assembly.core.inprocess import CellExecutor  # noqa: E402
from truss_assembly.core.planning import Planner  # noqa: E402


def _h(*arrays) -> str:
    """Short SHA-256 of the arrays' float64 bytes."""
    d = hashlib.sha256()
    for a in arrays:
        d.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    return d.hexdigest()[:16]


def mission_digest(config: Path, limit: int = 0, sequence_cache: Path | None = None,
                   solver: str = "") -> tuple[list[str], dict]:
    """Lines of the digest and the mission's headline figures (see module docstring)."""
    cfg = load_cell_config(config)
    setup = prepare_cell(cfg)
    if solver:
        setup = replace(setup, solver=solver)
    if sequence_cache is not None and sequence_cache.exists():
        res = pickle.loads(sequence_cache.read_bytes())
    else:
        res = cell_sequence(setup)          # as the sequencer node makes it (tie-break too)
        if sequence_cache is not None:
            sequence_cache.write_bytes(pickle.dumps(res))
    tasks = mission_tasks(setup.truss, res, setup.origin_m)
    if limit:
        tasks = tasks[:limit]
    lines = [f"sequence {_h([t.site for t in res.tasks], [t.robot_id for t in res.tasks])}"]
    inner = planner_plan_function(Planner(setup.planner_options.replace(time_budget_s=1e6)))

    def plan(req):
        ans = inner(req)
        tr = ans.trajectory
        lines.append(
            f"plan r{req.robot_id} task {req.task_index} seed {req.seed} t0 "
            f"{req.start_time_s!r} req {_h(req.start_state, req.goal_state)} keep-outs "
            f"{_h(*[np.r_[k.radius_m, k.centers.ravel(), k.times] for k in req.keep_outs])}"
            f" struts {_h(*[np.r_[c.a, c.b, c.radius_m] for c in req.struts])} -> "
            f"{ans.success} {ans.reason!r} " + (
                f"{_h(tr.impulse_times_s, tr.impulse_dv)} "
                f"{_h(tr.sample_times_s, tr.sample_states)} dv {tr.delta_v_mps!r} "
                f"clear {tr.min_clearance_m!r}" if tr is not None else ""))
        return ans

    ex = CellExecutor(replace(setup.coordination_options, time_budget_s=0.0,
                              time_budget_max_s=0.0),
                      setup.depots, plan, static_keep_outs=setup.static_keep_outs)
    c0 = time.process_time()
    m = ex.run(tasks)
    cpu = time.process_time() - c0
    for rec in ex.scheduler.records:
        lines.append(f"record task {rec.task.index} r{rec.task.robot_id} "
                     f"{rec.transfer_start_s!r} {rec.arrive_s!r} {rec.install_start_s!r} "
                     f"{rec.install_end_s!r} dv {rec.delta_v_mps!r} attempts {rec.attempts}")
    head = dict(installed=m.struts_assembled, success=bool(m.success),
                makespan_s=m.makespan_s, total_delta_v_mps=m.total_delta_v_mps,
                min_separation_m=m.min_separation_m,
                min_clearance_m=m.min_obstacle_clearance_m,
                plans=sum(line.startswith("plan ") for line in lines),
                rejected=len(ex.scheduler.rejected))
    lines.append("result " + " ".join(f"{k}={v!r}" for k, v in head.items()))
    lines.append("digest " + hashlib.sha256("\n".join(lines).encode()).hexdigest())
    head["mission_cpu_s"] = cpu
    return lines, head


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell.yaml")
    ap.add_argument("--limit", type=int, default=0, help="only the first N tasks (0: all)")
    ap.add_argument("--sequence-cache", type=Path, default=None,
                    help="pickle of the sequence: read when it exists, else written")
    ap.add_argument("--solver", default="",
                    help="sequencer solver instead of the config's (aco, greedy, ...)")
    ap.add_argument("--out", type=Path, default=None, help="write the digest lines here")
    args = ap.parse_args(argv)
    lines, head = mission_digest(args.config, args.limit, args.sequence_cache,
                                 args.solver)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    print(lines[-2])
    print(lines[-1])
    print(f"mission CPU {head['mission_cpu_s']:.1f} s (load {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
