"""``truss-cell check-truss TRUSS.yaml``: validate a truss file, print counts and rigidity.

Exit status 0 when valid (rigid or not; ``--require-rigid`` makes a non-rigid truss exit
1), 2 with a one-line error naming the file, id and field otherwise.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from truss_assembly.core.truss import load_truss


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("check-truss", help="validate a truss file",
                              description=__doc__.splitlines()[0])
    p.add_argument("truss", help="truss YAML file")
    p.add_argument("--require-rigid", action="store_true",
                   help="exit 1 unless rigidity rank == 3n - 6")
    p.add_argument("--max-rigidity-nodes", type=int, default=1500,
                   help="skip the (dense SVD) rank above this many nodes")
    p.set_defaults(func=handler)


def handler(args) -> int:
    t = load_truss(args.truss)
    types = Counter(t.sve_types)
    lengths = t.strut_lengths()
    rep = t.rigidity_report(args.max_rigidity_nodes)
    g = t.sve_graph()
    print(f"{t.name}: valid")
    print(f"  nodes {t.n_nodes}, struts {t.n_struts}, SVEs {t.n_sves} ("
          + ", ".join(f"{v} {k}" for k, v in sorted(types.items())) + ")")
    print(f"  strut length {lengths.min():.4f} .. {lengths.max():.4f} m"
          f"{' (all equal)' if np.ptp(lengths) < 1e-6 * lengths.max() else ''}")
    print(f"  SVE graph: {int(g.adjacency.sum()) // 2} adjacent pairs (shared node), "
          f"{int(g.shares_strut.sum()) // 2} sharing struts")
    if rep["rank"] is None:
        print(f"  rigidity: skipped (> {args.max_rigidity_nodes} nodes); 3n-6 = "
              f"{rep['required']}")
        return 0
    print(f"  rigidity: rank {rep['rank']} vs 3n-6 = {rep['required']} -> "
          f"{'rigid' if rep['rigid'] else 'NOT rigid'}"
          f" ({rep['redundant']} redundant strut(s))")
    return 1 if args.require_rigid and not rep["rigid"] else 0
