"""``truss-cell campaign SPEC.yaml --out DIR``: seeded in-process missions on Dask.

Runs every case of the spec (seeds x grid points, docs/campaign.md) that ``DIR/results.csv``
does not hold yet, on a ``LocalCluster`` of ``--workers`` processes on this machine
(loopback only) or on the cluster of ``--scheduler tcp://HOST:PORT``; writes one row per
mission to ``DIR/results.csv`` as each finishes and ``DIR/summary.md`` with its plots at
the end. ``--rerun-failures`` runs the failed cases again (replacing their rows).
Exit status: 0 when every case has a row, 1 when some are missing (cancelled by the
cluster), 2 for a bad spec or option, 130 when interrupted.
"""

from __future__ import annotations

import signal


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("campaign", help="run seeded missions over a parameter grid "
                              "on Dask", description=__doc__.splitlines()[0])
    p.add_argument("spec", help="campaign spec (YAML: config, mode, seeds, grid)")
    p.add_argument("--out", required=True, help="output folder (results.csv, summary.md)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes, 1 thread each (default: CPU count)")
    p.add_argument("--scheduler", default=None,
                   help="tcp://HOST:PORT of an existing Dask scheduler (instead of a "
                   "LocalCluster)")
    p.add_argument("--rerun-failures", action="store_true",
                   help="run the failed cases again, replacing their rows")
    p.add_argument("--retries", type=int, default=2,
                   help="times a case is resubmitted after its task failed (default 2)")
    p.set_defaults(func=handler)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def handler(args) -> int:
    from truss_assembly.campaign.runner import run_campaign
    from truss_assembly.campaign.spec import load_spec
    from truss_assembly.core.errors import UserError

    spec = load_spec(args.spec)
    if args.workers is not None and args.scheduler:
        raise UserError("--workers", str(args.workers), "not with --scheduler (the cluster "
                        "has its workers)")
    if args.retries < 0:
        raise UserError("--retries", str(args.retries), "expected >= 0")
    # a terminated campaign stops like an interrupted one: rows so far, summary, no workers
    signal.signal(signal.SIGTERM, _interrupt)
    outcome = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                           rerun_failures=args.rerun_failures, retries=args.retries)
    n = len(spec.cases())
    print(f"campaign: {len(outcome.rows)}/{n} missions in {args.out}/results.csv "
          f"({outcome.ran} run now, {outcome.skipped} already done, "
          f"{len(outcome.failed)} failed); summary: {outcome.summary}")
    if outcome.lost:
        print(f"campaign: {outcome.lost} cases were cancelled by the cluster: run the "
              "command again to run them")
    return 0 if len(outcome.rows) == n else 1
