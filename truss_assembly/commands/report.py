"""``truss-cell report BAG_OR_RUN_DIR``: PNG figures and a Markdown summary of a run.

Built from the run's bag alone (see :mod:`truss_assembly.report`). Writes into
``<run>/report/`` by default (``--out`` to choose); prints the Markdown file's path.
"""

from __future__ import annotations

import math

from truss_assembly.core.errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="write PNG figures and a Markdown summary of a run from its bag",
        description="Figures (3-D trajectories, inter-robot distances, Gantt chart, dV per "
        "manoeuvre) and tables (paper Tables 5 and 6) of a run, from its rosbag2 bag alone.")
    p.add_argument("bag", metavar="BAG_OR_RUN_DIR",
                   help="rosbag2 folder (with metadata.yaml), or a run folder holding bag/")
    p.add_argument("--out", default=None, help="output folder (default: <run>/report)")
    p.add_argument("--separation", type=float, default=None, metavar="M",
                   help="separation limit to draw, m (default: from the cell config stored "
                   "in the bag)")
    p.set_defaults(func=handler)


def handler(args) -> int:
    if args.separation is not None and not (math.isfinite(args.separation)
                                            and args.separation > 0):
        raise UserError("--separation", "value", f"must be a positive number of m, got "
                        f"{args.separation}")
    from truss_assembly.report import write_report

    rep = write_report(args.bag, args.out, args.separation)
    print(rep.markdown)
    return 0
