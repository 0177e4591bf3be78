"""Clearance queries against installed struts: KeepOutGrid._capsule_clearance against the
per-group loop it replaced (``_capsule_clearance_reference``), alternately in one process.

    python bench/keepout_clearance.py [--rounds 3]

Struts: the first 60, 240 and all 1,112 of ``config/trusses/octet_5x4x2_4m.yaml`` (radius
0.05 m); queries: clustered arc samples (random walks of 200 points, 0.05 m steps, from
random points in the truss's box) at the planner's 2.5 m cutoff; each pair of timings on
the same points, both results checked equal bit for bit. Prints new / old CPU per case.
Frame: the truss's (m).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")      # one core: one BLAS thread (before numpy loads)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.geometry import KeepOuts  # noqa: E402
from truss_assembly.core.geometry.grid import KeepOutGrid  # noqa: E402
from truss_assembly.core.truss import load_truss  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    truss = load_truss(ROOT / "config" / "trusses" / "octet_5x4x2_4m.yaml")
    ends = np.asarray(truss.nodes)[np.asarray(truss.strut_nodes)]
    lo, hi = ends.reshape(-1, 3).min(0), ends.reshape(-1, 3).max(0)
    rng = np.random.default_rng(0)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} cores (shared), Python "
          f"{platform.python_version()}; load {os.getloadavg()[0]:.1f}\n")
    print("| struts (groups) | points | new ms | old ms | new / old |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for n_struts in (60, 240, len(ends)):
        ko = KeepOuts(capsule_a=ends[:n_struts, 0], capsule_b=ends[:n_struts, 1],
                      capsule_radii=np.full(n_struts, 0.05))
        grid = KeepOutGrid(ko, 0.0, 1.0, 400)
        for n in (20, 200, 2000, 20000):
            walks = max(1, n // 200)
            start = lo + (hi - lo) * rng.random((walks, 1, 3))
            pts = (start + np.cumsum(rng.normal(scale=0.05, size=(walks, n // walks, 3)),
                                     axis=1)).reshape(-1, 3)
            assert np.array_equal(grid._capsule_clearance(pts, 2.5),
                                  grid._capsule_clearance_reference(pts, 2.5))
            reps = max(3, 20000 // n)
            new = old = 0.0
            for _ in range(args.rounds):
                t0 = time.process_time()
                for _ in range(reps):
                    grid._capsule_clearance(pts, 2.5)
                t1 = time.process_time()
                for _ in range(reps):
                    grid._capsule_clearance_reference(pts, 2.5)
                new, old = new + t1 - t0, old + time.process_time() - t1
            k = reps * args.rounds
            print(f"| {n_struts} ({len(grid._group_radii)}) | {len(pts)} | "
                  f"{1e3 * new / k:.2f} | {1e3 * old / k:.2f} | {new / old:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
