"""Benchmark of truss_assembly.core.dynamics: propagation throughput and YA-vs-truth error.

Prints Markdown tables for docs/benchmarks.md ("Relative dynamics"). Frame: target LVLH
(x radial out, y along-track, z orbit normal); SI units; t in s since periapsis.

    python bench/dynamics.py [--quick]

Runs single-threaded (BLAS threads pinned to 1 before numpy is imported) so the rates
are per core. Timings are the best of several repeats (the machine is shared).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from truss_assembly.core.dynamics import (  # noqa: E402
    Orbit,
    apply_stm_grid,
    propagate_nonlinear,
)
from truss_assembly.machine import cpu_name  # noqa: E402


def best(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def throughput(quick: bool) -> list[str]:
    o = Orbit(7.0e6, 0.1)
    rng = np.random.default_rng(0)
    N, M = (1000, 1000) if not quick else (1000, 300)
    reps = 3 if quick else 7
    x0 = rng.normal(size=(N, 6)) * [100, 100, 100, 0.1, 0.1, 0.1]
    t = np.linspace(0.0, 2 * o.period, M)
    phi = o.stm(0.0, t)
    rows = []

    s = best(lambda: o.true_anomaly(t.repeat(10)), reps)
    rows.append(("Kepler solve `true_anomaly` (e = 0.1)", f"{10 * M}", 10 * M / s, "anomalies"))
    s = best(lambda: o.stm(0.0, t.repeat(10)), reps)
    rows.append(("`stm(t0, t)` batched, common t0", f"{10 * M} times", 10 * M / s, "6x6 STMs"))
    s = best(lambda: o.stm(t.repeat(10)[::-1], t.repeat(10)), reps)
    rows.append(("`stm(t0, t)` batched, t0 and t arrays", f"{10 * M} pairs", 10 * M / s,
                 "6x6 STMs"))
    s = best(lambda: [o.stm(0.0, float(tt)) for tt in t[:100]], reps)
    rows.append(("`stm(t0, t)` scalar call (Python overhead)", "1", 100 / s, "calls"))
    s = best(lambda: apply_stm_grid(phi, x0), reps)
    rows.append(("propagate, STMs precomputed (`apply_stm_grid`, one GEMM)",
                 f"{N} states x {M} times", N * M / s, "state propagations"))
    s = best(lambda: o.propagate_grid(x0, 0.0, t), reps)
    rows.append(("propagate incl. STM computation (`propagate_grid`)",
                 f"{N} states x {M} times", N * M / s, "state propagations"))
    s = best(lambda: o.propagate(x0[:, None, :], 0.0, t), reps)
    rows.append(("`propagate(x0[:, None], t0, t)` (broadcast API)",
                 f"{N} states x {M} times", N * M / s, "state propagations"))
    xe = rng.normal(size=(M, 6))
    s = best(lambda: o.propagate(xe, 0.0, t), reps)
    rows.append(("`propagate` element-wise (one time per state)", f"{M} pairs", M / s,
                 "state propagations"))
    K = 256 * 20
    r0 = rng.normal(size=(K, 3)) * 50
    r1 = rng.normal(size=(K, 3)) * 50
    dts = rng.uniform(100, 3000, K)
    s = best(lambda: o.two_impulse(r0, np.zeros(3), r1, 0.0, dts), reps)
    rows.append(("`two_impulse` batched (eqs. 9-11, SVD singularity check)", f"{K} arcs",
                 K / s, "arcs"))
    x1 = np.array([50.0, -20, 10, 0.01, 0.02, -0.01])
    tn = np.linspace(0, o.period, 100)
    s = best(lambda: propagate_nonlinear(o, x1, 0.0, tn), 2 if quick else 3)
    rows.append(("`propagate_nonlinear` one orbit (rtol 1e-11)", "1 state, 100 outputs",
                 1 / s, "orbits"))

    out = ["| operation | batch | rate (per s, one core) | unit |", "|---|---|---:|---|"]
    out += [f"| {a} | {b} | {r:.3g} | {u} |" for a, b, r, u in rows]
    return out


def error_table(quick: bool) -> list[str]:
    seps = [1.0, 100.0, 1e3, 1e4]
    eccs = [0.0, 0.1, 0.5, 0.7]
    seeds = range(2 if quick else 5)
    out = ["| e | " + " | ".join(f"{s:g} m" for s in seps) + " |",
           "|---|" + "---:|" * len(seps)]
    for e in eccs:
        o = Orbit(7.0e6 / (1 - e), e)          # perigee radius 7000 km
        t0 = 0.3 * o.period
        t = t0 + np.linspace(0, o.period, 121)
        cells = []
        for sep in seps:
            worst_rel, worst_abs = 0.0, 0.0
            for seed in seeds:
                rng = np.random.default_rng(seed)
                x0 = o.drift_free(np.concatenate([rng.normal(size=3),
                                                  rng.normal(size=3) * o.n]), t0)
                x0 *= sep / np.linalg.norm(o.propagate(x0, t0, t)[:, :3], axis=1).max()
                xn = propagate_nonlinear(o, x0, t0, t)
                xl = o.propagate(x0, t0, t)
                err = np.linalg.norm(xn[:, :3] - xl[:, :3], axis=1).max()
                rel = err / np.linalg.norm(xn[:, :3], axis=1).max()
                worst_rel, worst_abs = max(worst_rel, rel), max(worst_abs, err)
            cells.append(f"{worst_rel:.2e} ({worst_abs:.2g} m)")
        out.append(f"| {e:g} | " + " | ".join(cells) + " |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller batches, fewer repeats")
    args = ap.parse_args(argv)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} logical CPUs (shared), "
          f"Python {platform.python_version()}, numpy {np.__version__}, BLAS threads 1"
          f"{', --quick' if args.quick else ''}.\n")
    print("**Throughput** (target orbit a = 7000 km, e = 0.1; best of repeats):\n")
    print("\n".join(throughput(args.quick)))
    print("\n**Linear (Yamanaka–Ankersen) vs nonlinear two-body truth** over one orbit: "
          "max position error / max separation (max absolute error), worst of "
          f"{2 if args.quick else 5} random drift-free relative orbits whose linear "
          "max separation is the column value; perigee radius 7000 km:\n")
    print("\n".join(error_table(args.quick)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
