"""Scale benchmark: ``truss-cell run`` with many robots on a generated octet truss.

    python bench/scale.py [--robots N] [--cells NX NY NZ] [--quick] [--timeout S]
    python bench/scale.py --generate          # (re)writes config/cell_scale.yaml and
                                              # config/trusses/octet_<nx>x<ny>x<nz>_4m.yaml
    python bench/scale.py --generate --plume-length 8 --access-aware --solver disassembly \
        --config-name cell_scale_8m.yaml      # the 240-strut block, the paper cell's cone
    python bench/scale.py --generate --cells 5 4 2 --plume-length 8 --access-aware \
        --solver disassembly --config-name cell_scale_1k.yaml   # 1,112 struts, same cone

(``--access-aware``: access judged while the colony orders, ``aco.access_aware``, and the
sites chosen among every standoff direction; ``--solver disassembly``: the sequencer's
SVE order found by peeling the truss so that every site keeps plume-free access
(core/sequencing/disassembly.py). The 4 m cone of ``cell_scale.yaml`` leaves no site
without access, and there they would only cost sequencing time.)

Each case writes a cell config (a copy of ``config/cell.yaml`` with the cell, truss and
depots replaced, see :func:`write_cell`) into a temporary folder, runs the whole cell as
separate ROS 2 processes (``python -m truss_assembly.cli run``, isolated domain, localhost
discovery) and reads the run's ``summary.json``: struts installed (from the bag), wall time
(s, start to the cell stopped), makespan (s of sim time), total delta-v, and per node the
CPU time (s, user + system) each process reported when it ended; the whole run's CPU
(``truss-cell run`` and every node it waited for) comes from ``getrusage(RUSAGE_CHILDREN)``.
Prints Markdown tables for docs/benchmarks.md ("Scale").

The truss: :func:`truss_assembly.core.lattice.octet_truss` with 4 m struts (2.83 m lattice
spacing), install sites 1.5 m off each strut's axis (every site is >= 0.98 m from every
other strut's axis for the 2 x 2 x 2 block, so no robot installs from inside another
strut's keep-out: body 0.5 + margin 0.2 + strut radius 0.05 = 0.75 m), placed with its
centre at the LVLH origin. Depots: ``robots`` points on a sphere (Fibonacci lattice)
around the truss, ``depot_clearance_m`` beyond its circumscribed radius; one static
keep-out sphere 6 m below the depot sphere. Frame: target
LVLH (x radial out, y along-track, z orbit normal); SI units; times in s.

``--quick``: 10 robots on the 2 x 2 x 2 block (240 struts), the default; without it also
``--cells`` blocks given. Timings are noisy on a shared machine: the table names it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.lattice import octet_truss  # noqa: E402
from truss_assembly.core.truss import Truss  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402

STRUT_LENGTH_M = 4.0
SITE_STANDOFF_M = 1.5
STRUT_RADIUS_M = 0.05
#: m, slant length of the robots' exhaust keep-out cone (eq. 14) in the scale cell. The
#: paper cell's 8 m cone spans ~3 lattice cells (2.83 m) of a dense 3-D block: a robot
#: installing at a site 1.5 m off the block's face or inside it then often has no way out
#: whose exhaust misses every installed strut (the access analysis finds no straight
#: plume-free corridor wider than 0.62 m for strut 28, 189th of the 2 x 2 x 2 block: the
#: in-process run stopped there, a ROS run got past it after many seeds and delays). A
#: 4 m cone (about 1.4 cells) still keeps every burn's exhaust off the struts, robots and
#: keep-outs; ``--plume-length 8`` re-runs with the paper cell's.
PLUME_LENGTH_M = 4.0


def scale_truss(nx: int, ny: int, nz: int, strut_length_m: float = STRUT_LENGTH_M,
                site_standoff_m: float = SITE_STANDOFF_M,
                strut_radius_m: float = STRUT_RADIUS_M) -> Truss:
    """Octet block ``nx x ny x nz`` (cubic cells) with ``strut_length_m`` (m) struts, sites
    ``site_standoff_m`` (m) off the axes, struts of radius ``strut_radius_m`` (m);
    structure frame with the block's corner at the origin."""
    t = octet_truss(nx, ny, nz, strut_length_m, name=f"octet_{nx}x{ny}x{nz}_"
                    f"{strut_length_m:g}m", validate=False)
    data = t.to_dict()
    data.update(site_standoff_m=site_standoff_m, strut_radius_m=strut_radius_m)
    return Truss.from_dict(data, source=data["name"])


def fibonacci_sphere(n: int, radius_m: float) -> np.ndarray:
    """(n, 3) points spread evenly on a sphere of ``radius_m`` (m) about the origin."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    return radius_m * np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def truss_yaml(truss: Truss, header: str = "") -> str:
    """The truss file text (the format :func:`truss_assembly.core.truss.load_truss` reads)."""
    d = truss.to_dict()
    lines = [header.rstrip("\n")] if header else []
    lines += [f"name: {d['name']}", f"strut_radius_m: {d['strut_radius_m']}",
              f"site_standoff_m: {d['site_standoff_m']}", "nodes:"]
    lines += [f"  {k}: [{', '.join(f'{float(c):.12f}' for c in v)}]"
              for k, v in d["nodes"].items()]
    lines += ["struts:"] + [f"  {k}: [{v[0]}, {v[1]}]" for k, v in d["struts"].items()]
    lines += ["sves:"]
    for k, v in d["sves"].items():
        ids = ", ".join(map(str, v["struts"]))
        lines.append(f"  {k}: {{type: {v['type']}, struts: [{ids}]}}")
    return "\n".join(lines) + "\n"


def write_cell(folder: Path, cells: tuple[int, int, int], robots: int,
               depot_clearance_m: float = 5.0, name: str | None = None,
               config_name: str = "cell_scale.yaml",
               base_config: Path = ROOT / "config" / "cell.yaml", aco_ants: int = 4,
               aco_iterations: int = 5, sim_rate: float = 200.0,
               strut_length_m: float = STRUT_LENGTH_M, sites: str = "access",
               plume_length_m: float | None = None, access_aware: bool = False,
               solver: str | None = None) -> Path:
    """Write ``folder/trusses/<truss>.yaml`` and ``folder/<config_name>`` (``base_config``
    with ``cell.*``, ``robots.depot_positions_m``, ``keep_outs.*``, the sequencer's
    ``aco.ants``/``aco.iterations``, ``sequencer.sites`` (``sites``: access-aware by
    default), ``aco.access_aware`` (``access_aware``: access judged while the colony
    orders, with ``access.candidates`` = every standoff direction), ``sequencer.solver``
    (``solver``; None: the base config's), ``sim.rate`` (sim s
    per wall s) and the coordinator's ``startup_timeout_s``
    (600 s), ``lead_time_s`` (4 s of wall time: 4 x rate s), ``dispatch_margin_s`` (2 x rate
    s), ``plan_time_budget_s`` (1.5 s, doubled up to 6 s), ``park_after_installs``
    (1: home after every installation) and ``park_lead_s`` (400 s) replaced);
    returns the config path. Depots: ``robots`` points on a sphere about the truss centre
    (put at the LVLH origin), ``depot_clearance_m`` (m) beyond the farthest node."""
    truss = scale_truss(*cells, strut_length_m=strut_length_m)
    plume_length_m = PLUME_LENGTH_M if plume_length_m is None else plume_length_m
    folder = Path(folder)
    (folder / "trusses").mkdir(parents=True, exist_ok=True)
    tfile = folder / "trusses" / f"{truss.name}.yaml"
    tfile.write_text(truss_yaml(truss, header=(
        f"# Generated by bench/scale.py: octet truss {cells[0]} x {cells[1]} x {cells[2]} "
        f"cubic cells, {truss.n_struts} struts of {strut_length_m:g} m,\n# {truss.n_sves} SVEs "
        f"(tetrahedra + square pyramids), sites {SITE_STANDOFF_M:g} m off the strut axes. "
        "Positions: m, structure frame.")))
    centre = truss.nodes.mean(axis=0)
    reach = float(np.linalg.norm(truss.nodes - centre, axis=1).max())
    depots = fibonacci_sphere(robots, reach + depot_clearance_m)
    raw = yaml.safe_load(Path(base_config).read_text())
    common = raw["/**"]["ros__parameters"]
    common["cell"].update(name=name or f"scale_{robots}r_{truss.name}",
                          truss_file=f"trusses/{tfile.name}", num_robots=int(robots),
                          truss_origin_m=[float(-c) for c in centre])
    common["robots"]["depot_positions_m"] = [round(float(v), 6) for v in depots.ravel()]
    # exhaust keep-out cone (eq. 14) of PLUME_LENGTH_M, not the paper cell's 8 m: see
    # PLUME_LENGTH_M for why a dense block needs the shorter cone
    common["robots"]["plume_length_m"] = float(plume_length_m)
    # the colony's cost grows with SVEs x crew permutations (10 robots: 720 crews of 3 per
    # pyramid); a few ants and iterations keep the sequencer's share of the run small
    raw["sequencer"]["ros__parameters"]["aco"].update(ants=aco_ants, iterations=aco_iterations)
    # install sites chosen along the sequence for access (core/access.py): the static
    # sites of inner struts end up behind struts installed before them in a 3-D block
    raw["sequencer"]["ros__parameters"]["sequencer"]["sites"] = sites
    # plume-free access judged while the colony orders (core/sequencing/access_guard.py),
    # not only on its order afterwards; the sites are then chosen among every standoff
    # direction, so a site the colony judged accessible gets an accessible direction
    # (with the 6 best by clearance only, 2 of the 3 sites left on the 128-strut block)
    sequencer = raw["sequencer"]["ros__parameters"]
    sequencer["aco"]["access_aware"] = bool(access_aware)
    if access_aware:
        sequencer["access"]["candidates"] = int(sequencer["access"]["n_angles"])
    if solver is not None:
        sequencer["sequencer"]["solver"] = solver
    # the coordinator waits for the sequence that long (s of wall time)
    co = raw["coordinator"]["ros__parameters"]["coordination"]
    co["startup_timeout_s"] = 600.0
    # slower sim time, longer leads: 16 processes on a shared 2-core machine answer late;
    # sim s per wall s, and s of sim time a departure / a command precedes its action
    raw["simulator"]["ros__parameters"]["sim"]["rate"] = sim_rate
    # 10 ticks per wall second: every tick publishes /clock and 10 robot states (recorded,
    # and read by the coordinator and markers) and writes the state file
    raw["simulator"]["ros__parameters"]["sim"]["tick_s"] = sim_rate / 10.0
    # the same wall-time margins at any rate: 4 s of lead, 2 s of dispatch margin
    co["lead_time_s"] = 4.0 * sim_rate
    co["dispatch_margin_s"] = 2.0 * sim_rate
    # every robot leaves the block right after its installation and waits at its depot:
    # a robot holding inside the growing block gets closed in by the struts installed
    # around it -- every way out then points its exhaust (eq. 14) at struts behind it
    # (the 2 x 2 x 2 block stopped at 136/240 so when robots held until a round of the
    # crew later); out again at most a transfer's T_max (400 s) before it can start
    co["park_after_installs"] = 1
    co["park_lead_s"] = 400.0
    co["clear_way_m"] = 4.0             # robots holding in a failed transfer's way go home
    co["plan_time_budget_s"] = 1.5      # s of planner wall time per request (9 moving
                                        # keep-outs; 0.5 s ran out on a loaded machine)
    co["plan_time_budget_max_s"] = 6.0  # doubled up to this after a budget ran out (the
                                        # tight approaches deep in the block need it)
    # one static keep-out (a service module) below the depot sphere, clear of every depot
    common["keep_outs"] = {"centers_m": [0.0, 0.0, -(reach + depot_clearance_m + 6.0)],
                           "radii_m": [1.5]}
    path = folder / config_name
    path.write_text(
        f"# Generated by bench/scale.py (write_cell): config/cell.yaml with {robots} robots on "
        f"{truss.name}\n# ({truss.n_struts} struts), depots on a sphere of radius "
        f"{reach + depot_clearance_m:.2f} m about the truss centre (LVLH origin),\n"
        "# one static keep-out sphere below the depots. SI units, LVLH frame.\n"
        + yaml.safe_dump(raw, sort_keys=False, default_flow_style=None, width=100))
    return path


def run_cell(config: Path, out: Path, seed: int = 1, timeout_s: float = 1800.0,
             env: dict | None = None) -> dict:
    """Run ``truss-cell run`` on ``config`` into ``out``; returns the summary plus
    ``exit``, ``run_cpu_s`` (CPU s of the run process and all its waited-for nodes) and
    ``stderr_tail``."""
    env = dict(os.environ if env is None else env)
    if not env.get("ROS_DOMAIN_ID"):
        # hold a domain id the cooperating tests / benches do not use (lock files of
        # test/ros_helpers.py); truss-cell run's own pick is random and can collide with
        # another cell on a shared machine
        sys.path.insert(0, str(ROOT / "test"))
        from ros_helpers import allocate_domain_id

        with allocate_domain_id() as domain:
            return run_cell(config, out, seed, timeout_s, dict(env, ROS_DOMAIN_ID=str(domain)))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(v, "1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "truss_assembly.cli", "run", "--config", str(config),
         "--out", str(out), "--seed", str(seed), "--timeout", str(timeout_s), "--quiet"],
        env=env, capture_output=True, text=True, timeout=timeout_s + 120)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary_path = Path(out) / "summary.json"
    data = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    data.update(exit=proc.returncode, outer_wall_s=wall,
                run_cpu_s=(after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
                stderr_tail=proc.stderr[-2000:])
    return data


def _node_group(label: str) -> str:
    return "planner_* (each)" if label.startswith("planner_") else label


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--cells", type=int, nargs=3, action="append", metavar=("NX", "NY", "NZ"),
                    help="octet blocks to run (default 2 2 2); repeatable")
    ap.add_argument("--quick", action="store_true", help="10 robots, 2 x 2 x 2 block only")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strut-length", type=float, default=STRUT_LENGTH_M,
                    help=f"m (default {STRUT_LENGTH_M:g}); sites stay {SITE_STANDOFF_M:g} m off")
    ap.add_argument("--plume-length", type=float, default=PLUME_LENGTH_M,
                    help="m, robots.plume_length_m of the scale cell (module doc)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="s of wall time per run")
    ap.add_argument("--keep", type=Path, default=None, help="keep the runs in this folder")
    ap.add_argument("--access-aware", action="store_true",
                    help="aco.access_aware on (access judged while the colony orders)")
    ap.add_argument("--sim-rate", type=float, default=200.0,
                    help="sim s per wall s of the runs (sim.rate; with sim.lockstep the clock "
                         "still waits for late plans)")
    ap.add_argument("--solver", default=None,
                    help="sequencer.solver of the written cell (default: config/cell.yaml's)")
    ap.add_argument("--generate", action="store_true",
                    help="write config/<--config-name> and its truss file, run nothing")
    ap.add_argument("--config-name", default="cell_scale.yaml",
                    help="file name of the cell config --generate writes under config/")
    args = ap.parse_args(argv)
    blocks = [tuple(c) for c in (args.cells or [(2, 2, 2)])]
    if args.generate:
        path = write_cell(ROOT / "config", blocks[0], args.robots,
                          config_name=args.config_name, strut_length_m=args.strut_length,
                          plume_length_m=args.plume_length, access_aware=args.access_aware,
                          solver=args.solver)
        print(f"wrote {path}")
        return 0
    if args.quick:
        blocks, args.robots, args.strut_length = [(2, 2, 2)], 10, STRUT_LENGTH_M
    rows = []
    base = args.keep or Path(tempfile.mkdtemp(prefix="scale_bench_"))
    for cells in blocks:
        folder = base / f"{args.robots}r_{cells[0]}x{cells[1]}x{cells[2]}"
        config = write_cell(folder / "config", cells, args.robots,
                            strut_length_m=args.strut_length,
                            plume_length_m=args.plume_length, access_aware=args.access_aware,
                            solver=args.solver, sim_rate=args.sim_rate)
        truss = scale_truss(*cells, strut_length_m=args.strut_length)
        print(f"running {args.robots} robots on {truss.name} ({truss.n_struts} struts, "
              f"{truss.n_sves} SVEs) ...", file=sys.stderr, flush=True)
        s = run_cell(config, folder / "run", args.seed, args.timeout)
        if s["exit"] != 0:
            print(s["stderr_tail"], file=sys.stderr)
        rows.append((cells, truss, s))
    print(f"Machine: {cpu_name()}, {os.cpu_count()} cores (shared), Python "
          f"{platform.python_version()}; seed {args.seed}.\n")
    print("| robots | truss | struts | SVEs | exit | installed | checks | wall s | makespan s "
          "(sim) | predicted s | robots installing | total dV m/s | min sep m | run CPU s |")
    print("| ---: | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: "
          "| ---: | ---: |")
    for _cells, truss, s in rows:
        def f(k, fmt="{:.1f}", s=s):
            v = s.get(k)
            return "-" if v is None else fmt.format(v)
        checks = "-" if "checks_passed" not in s else (
            "pass" if s["checks_passed"] else "; ".join(s.get("problems", []))[:300])
        installing = len({e["robot"] for e in s.get("task_log", [])
                          if e.get("install_end_s") is not None}) if s.get("task_log") else "-"
        print(f"| {args.robots} | {truss.name} | {truss.n_struts} | {truss.n_sves} | "
              f"{s['exit']} | {s.get('struts_assembled', '-')} | {checks} | "
              f"{f('wall_time_s')} | {f('makespan_s')} | {f('predicted_makespan_s')} | "
              f"{installing} | {f('total_delta_v_mps', '{:.2f}')} | "
              f"{f('min_separation_m', '{:.2f}')} | {s['run_cpu_s']:.1f} |")
    for _cells, truss, s in rows:
        cpu = s.get("cpu_time_s") or {}
        if not cpu:
            continue
        groups: dict[str, list[float]] = {}
        for label, sec in cpu.items():
            groups.setdefault(_node_group(label), []).append(sec)
        wall = s.get("wall_time_s") or float("nan")
        print(f"\nPer-node CPU, {args.robots} robots on {truss.name} (wall {wall:.1f} s):\n")
        print("| process | CPU s | CPU % of wall |")
        print("| --- | ---: | ---: |")
        for g, vals in sorted(groups.items(), key=lambda kv: -max(kv[1])):
            v = float(np.mean(vals))
            label = g if len(vals) == 1 else f"{g} (mean of {len(vals)}, max {max(vals):.1f})"
            print(f"| {label} | {v:.1f} | {100.0 * v / wall:.0f} |")
        print(f"| all nodes | {sum(cpu.values()):.1f} | {100.0 * sum(cpu.values()) / wall:.0f} |")
    return 0 if all(s["exit"] == 0 for *_, s in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
