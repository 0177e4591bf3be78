"""``truss-cell run``: the main job -- the whole cell as separate ROS 2 processes.

    truss-cell run [--config config/cell.yaml] [--out runs/NAME] [--seed N] [--timeout S]

Prints ``config: <path>`` (the cell config it found) first, then:

1. Starts every node as its own process over DDS on loopback: ``recorder`` (writing
   ``OUT/bag/``, MCAP, with the config text in its custom data), ``simulator`` (started
   paused), ``sequencer``, one ``planner`` per robot (namespace ``/robot_<i>``), the
   ``coordinator``, ``markers`` (RViz markers on ``/visualization/markers``) and, when
   ``zenoh_bridge.enabled`` is true in the config, ``zenoh_bridge``; each with the cell
   config (``--params-file`` and ``config_file``). The processes get an isolated
   ``ROS_DOMAIN_ID`` (unless the user set one), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
   and ``ROS_LOG_DIR=OUT/ros_log``; their output goes to ``OUT/logs/<node>.log``.
2. Waits for the action server and for the recorder to be subscribed to every cell topic,
   then lets sim time run (``sim.paused`` false): nothing is published on the volatile
   topics before the recorder listens, so the bag holds every message (each node prints
   its publish counts when it ends; the run compares them with the bag). Sends the
   ``ExecuteAssembly`` goal on ``/assembly/execute`` and shows the feedback (struts
   installed / total, current task, sim time).
3. Pauses the simulator when the mission ends, then always (``finally``) stops every
   process it started: SIGINT, then SIGTERM, then SIGKILL; the recorder and the Zenoh
   bridge last, so the bag is closed with everything in it. Ctrl-C (SIGINT) or SIGTERM
   to ``truss-cell run`` ends the mission there ("interrupted", exit 1): the cell is
   stopped the same way (the nodes run in their own sessions, so a terminal's Ctrl-C
   reaches only the run, which stops them in order) and the bag, summary and report
   are written for what happened up to then.
4. Reads the bag back (:mod:`truss_assembly.core.runlog`), checks the run from it against
   the config's limits (:class:`~truss_assembly.core.runlog.RunLimits`) and writes
   ``OUT/summary.json``: ``truss``, ``robots``, ``struts_total``, ``struts_assembled``,
   ``task_log`` (per strut in execution order: ``strut``, ``sve``, ``robot``,
   ``transfer_start_s``, ``arrive_s``, ``install_start_s``, ``install_end_s``,
   ``delta_v_mps``), ``min_separation_m``, ``min_obstacle_clearance_m``,
   ``total_delta_v_mps``, ``makespan_s`` (s of sim time), ``predicted_makespan_s`` (s,
   the execution model's prediction for the first sequence:
   :class:`~truss_assembly.core.sequencing.execution.ExecutionModel`),
   ``model_makespan_s`` (s, the sequencer's time model; each sequence's
   ``assembly_time_s`` is in ``sequences``), ``wall_time_s`` (start to the cell
   stopped), plus the action's result, the domain id, ``published`` (the nodes' own
   counts) and the checks' findings. Then writes the report (``OUT/report/``:
   :func:`truss_assembly.report.write_report`).

``--skip planner`` (or ``planner_<i>``, any other process name but the recorder, comma-
separated) starts those nodes nowhere: they run elsewhere, e.g. on another host of the same
``ROS_DOMAIN_ID`` with discovery over the network (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
or ``ROS_STATIC_PEERS``), started there with the same command lines (``python -m
truss_assembly.nodes.<node> --ros-args --params-file CONFIG ...``); the run waits for them
as for its own. Their publish counts are not in ``OUT/logs`` (planners publish nothing).

Supervision (README ``## Reliability``). While the mission runs, the run watches its
processes: one that dies unexpectedly (other than the recorder) is started again with the
same arguments (its log continues in the same file) and the event is recorded in
``summary.json`` as ``recoveries: [{node, died_wall_s, recovered_wall_s, recovery_s}]``
(s of wall time since the run started; recovered = serving again: a planner's service is
there, the simulator publishes ``/clock`` again, a coordinator accepted the re-sent goal,
other nodes when their process is up again). The simulator resumes from
``OUT/simulator_state.pkl`` (``sim.state_file``), the coordinator from
``OUT/coordinator_state.json`` (``coordination.state_file``) and the simulator's latched
``/simulator/installed``; when the coordinator died the run sends the ``ExecuteAssembly``
goal again. At most ``MAX_RESTARTS`` restarts per process. ``--kill LABEL@S`` (repeatable,
for crash tests and ``bench/crash_recovery.py``) SIGKILLs process LABEL S s of wall time
after the goal was sent; ``LABEL@S:busy`` waits after that for the process's next
``plan request received`` log line (planners with ``debug.answer_delay_s`` > 0) and kills
it 0.1 s later, while it is answering; ``LABEL@S:lost`` (or ``:busy+lost``) kills it for
good -- it is not restarted (a robot whose planner is gone: the coordinator retires the
robot after ``coordination.robot_lost_after_s`` and has the sequencer replan without it;
``summary.json`` lists such processes in ``lost``). With recoveries or lost processes, a
topic may have more messages in the bag than the nodes counted (a killed process never
prints its counts): the check is then recorded >= published.

``--dry-run`` does the config checks a run does first (the same core functions the nodes
use), prints the config path, the cell and the processes a run would start, and starts
nothing (exit 0; 1 when the interfaces are not importable).

Exit status 0 only when every strut is installed (from the bag) and the checks pass; 1
otherwise; 2 for a bad config or output folder (one line, no traceback).
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import sys
import time
from dataclasses import asdict
from pathlib import Path

from truss_assembly.commands.supervisor import CellProcesses, KillSpec, StopRequest, Supervisor
from truss_assembly.core.cell_config import (
    completed_parameters,
    dispersion_options,
    execution_model,
    orbit_spec,
    planner_options,
    robot_spec,
    run_limits,
)
from truss_assembly.core.config import CellConfig, default_config_path, load_cell_config
from truss_assembly.core.errors import UserError

PUBLISH_COUNTS_PREFIX = "published message counts: "   # = nodes.base.PUBLISH_COUNTS_PREFIX
CPU_TIME_PREFIX = "cpu time s: "                        # = nodes.base.CPU_TIME_PREFIX


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run the whole cell (node graph) and record it",
        description="Run the assembly cell as separate ROS 2 processes, record a bag and "
                    "write OUT/summary.json and OUT/report/.")
    p.add_argument("--config", type=Path, default=None,
                   help="cell configuration (ros__parameters YAML); default config/cell.yaml")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default runs/<cell>-<date>-<time>); must not hold a "
                        "bag already")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the sequencer (aco.seed) and of the plan requests "
                        "(coordination.base_seed); default: the config's")
    p.add_argument("--timeout", type=float, default=300.0,
                   help="s of wall time for the whole mission (default 300)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--no-report", action="store_true", help="skip OUT/report/")
    p.add_argument("--skip", default="", metavar="NODES",
                   help="comma-separated nodes NOT to start here because they run elsewhere "
                        "(e.g. on another host of the same ROS domain): 'planner' (every "
                        "robot's), 'planner_<i>', or any other process name but recorder")
    p.add_argument("--kill", action="append", default=[],
                   metavar="LABEL@S[:busy|:lost|:busy+lost]",
                   help="crash test: SIGKILL process LABEL (e.g. planner_1, simulator, "
                        "coordinator) S s of wall time after the goal is sent; busy: while "
                        "it answers a request; lost: never restart it")
    p.add_argument("--dry-run", action="store_true",
                   help="check the config, print what a run would start, start nothing")
    from truss_assembly.commands.view import add_live_view_options

    add_live_view_options(p)           # --view [--web [--port P] | --save FILE.rrd]
    p.set_defaults(func=handler)


def publish_counts(log_dir: Path) -> dict[str, int]:
    """Sum of the ``published message counts: {...}`` lines in ``log_dir/*.log``."""
    total: dict[str, int] = {}
    for path in sorted(Path(log_dir).glob("*.log")):
        for line in path.read_text(errors="replace").splitlines():
            if line.startswith(PUBLISH_COUNTS_PREFIX):
                for topic, n in json.loads(line[len(PUBLISH_COUNTS_PREFIX):]).items():
                    total[topic] = total.get(topic, 0) + int(n)
    return dict(sorted(total.items()))


def cpu_times(log_dir: Path) -> dict[str, float]:
    """CPU time (s, user + system) of each process, from the ``cpu time s: X`` line its node
    prints when it ends (``{label: seconds}``)."""
    out: dict[str, float] = {}
    for path in sorted(Path(log_dir).glob("*.log")):
        for line in path.read_text(errors="replace").splitlines():
            if line.startswith(CPU_TIME_PREFIX):
                out[path.stem] = float(line[len(CPU_TIME_PREFIX):])
    return out


def run_env(out: Path) -> dict:
    """Environment of the run: isolated domain unless the user set one, localhost
    discovery, logs under OUT."""
    env = dict(os.environ)
    if not env.get("ROS_DOMAIN_ID"):
        env["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() ^ time.time_ns()).randint(1, 100))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_LOG_DIR"] = str(out / "ros_log")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def cell_topics(n: int) -> list[str]:
    """Every topic a run records (the recorder must be subscribed to all before time runs)."""
    from truss_assembly.nodes import conversions as cv
    from truss_assembly.nodes.markers import TOPIC as MARKERS

    topics = [cv.TOPIC_CLOCK, cv.TOPIC_TRUSS, cv.TOPIC_SEQUENCE, cv.TOPIC_STATUS,
              cv.TOPIC_INSTALLED, MARKERS]
    for r in range(1, n + 1):
        topics += [cv.robot_topic(r, leaf) for leaf in ("odom", "odom_estimate", "state",
                                                        "burns", "off_plan", "trajectory",
                                                        "path")]
    return topics


def check_config(cfg: CellConfig) -> dict:
    """The checks a run makes before it starts anything, with the core functions the nodes
    use: robots, crews (none larger than the cell), depots, truss file, limits. Returns
    ``{name, num_robots, truss, crew, limits, zenoh}``; raises :class:`UserError` (file,
    field, problem) for the first problem."""
    from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options
    from truss_assembly.core.truss import load_truss

    n = cfg.get("cell.num_robots", kind=int)
    if n < 1:
        raise UserError(cfg.path, "cell.num_robots", f"must be >= 1, got {n}")
    name = cfg.get("cell.name", "cell", kind=str)
    crew = dict(sequencer_options(cfg).crew)
    for typ, k in sorted(crew.items()):
        if k > n:
            raise UserError(cfg.path, f"crew.{typ}", f"{k} robots per {typ}, but "
                            f"cell.num_robots is {n}")
    fleet_of_cell(cfg)
    orbit, robot = orbit_spec(cfg), robot_spec(cfg)     # UserError names the field
    planner_options(cfg)
    truss_path = cfg.resolve(cfg.get("cell.truss_file", kind=str))
    if not truss_path.is_file():
        raise UserError(cfg.path, "cell.truss_file", f"{truss_path} not found")
    truss = load_truss(truss_path)
    for typ in sorted(set(truss.sve_types) - set(crew)):
        raise UserError(cfg.path, f"crew.{typ}", f"missing: the truss has {typ} SVEs")
    return {"name": name, "num_robots": n, "truss": truss, "crew": crew,
            "limits": run_limits(cfg),
            "zenoh": cfg.get("enabled", False, kind=bool, node="zenoh_bridge"),
            "spec": {"orbit": asdict(orbit), "robot": asdict(robot),
                     "completed_from_defaults": [p.name for p in completed_parameters(cfg)],
                     "dispersions": dispersion_options(cfg).as_dict()}}


def process_labels(n: int, zenoh: bool) -> list[str]:
    """The processes of a run, in start order."""
    return (["recorder", "simulator", "sequencer"] + [f"planner_{r}" for r in range(1, n + 1)]
            + ["coordinator", "markers"] + (["zenoh_bridge"] if zenoh else []))


def skip_set(spec: str, n: int, zenoh: bool) -> frozenset[str]:
    """``--skip`` parsed: process labels (``planner_<i>``) and node names (``planner``) of
    :func:`process_labels`; raises :class:`UserError` for unknown names and the recorder
    (the bag is written where the run is)."""
    names = frozenset(x.strip() for x in spec.split(",") if x.strip())
    known = set(process_labels(n, zenoh)) | {"planner"}
    for x in sorted(names):
        if x not in known:
            raise UserError("--skip", x, f"unknown node (one of {', '.join(sorted(known))})")
        if x == "recorder":
            raise UserError("--skip", x, "the recorder runs where the run is (the bag)")
    return names


def _dry_run(config: Path, info: dict) -> int:
    t = info["truss"]
    crew = ", ".join(f"{k} {v}" for k, v in sorted(info["crew"].items()))
    print(f"cell {info['name']!r}: {info['num_robots']} robots, truss {t.name} "
          f"({t.n_struts} struts, {t.n_sves} SVEs), crew: {crew}")
    lim = info["limits"]
    print(f"limits: separation {lim.min_separation_m} m, robot radius {lim.robot_radius_m} m, "
          f"{len(lim.keep_outs)} static keep-out(s)")
    print("would start: " + ", ".join(process_labels(info["num_robots"], info["zenoh"])))
    try:
        from truss_assembly_interfaces.action import ExecuteAssembly  # noqa: F401
    except ImportError as exc:
        print(f"interfaces truss_assembly_interfaces: NOT importable ({exc})")
        return 1
    print("interfaces truss_assembly_interfaces: importable")
    return 0


def handler(args) -> int:
    wall0 = time.monotonic()
    config = Path(args.config or default_config_path()).resolve()
    print(f"config: {config}", flush=True)
    cfg = load_cell_config(config)
    info = check_config(cfg)
    if args.dry_run:
        return _dry_run(config, info)
    n, name, limits, zenoh = info["num_robots"], info["name"], info["limits"], info["zenoh"]
    from truss_assembly.core.cell_run import depots_from_config

    # the execution model's prediction of the mission, for summary.json (from the bag's
    # sequence): the planners' surrogate and the coordinator's rules of this config
    prediction = (execution_model(cfg), depots_from_config(cfg))
    if args.timeout <= 0 or not math.isfinite(args.timeout):
        raise UserError("--timeout", "value", f"must be > 0 s, got {args.timeout}")
    skip = skip_set(args.skip, n, zenoh)
    from truss_assembly.commands.view import live_view_note, live_view_params

    view = live_view_params(args)      # None without --view; option errors before starting
    out = Path(args.out or Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    if (out / "bag").exists():
        raise UserError(out, "bag", "exists already: choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    out = out.resolve()
    env = run_env(out)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "ROS_LOG_DIR")})
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    say(f"truss-cell run: {name}, {n} robots, domain {env['ROS_DOMAIN_ID']}, output {out}")
    completed = info["spec"]["completed_from_defaults"]
    if completed:
        say(f"not in the config, every node uses the default: {', '.join(completed)}")

    kills = [_kill_spec(k) for k in args.kill]
    stop = StopRequest()                  # SIGTERM = Ctrl-C here; both acted on by polling
    previous_int = signal.signal(signal.SIGINT, stop.handler)
    previous_term = signal.signal(signal.SIGTERM, stop.handler)
    cell = CellProcesses(out, env, config)
    cell.skip = skip
    supervisor = Supervisor(cell, n, wall0 + args.timeout, say, args.quiet, wall0=wall0,
                            kills=kills, stop=stop)
    result = None
    error = ""

    def start(label: str, node: str, *rest, **kw) -> None:
        stop.check()
        cell.start(label, node, *rest, **kw)
    try:
        start("recorder", "recorder", params={"bag_path": str(out / "bag")})
        start("simulator", "simulator", params={
            "sim.paused": True, "sim.state_file": str(out / "simulator_state.pkl")})
        seed = None if args.seed is None else {"aco.seed": args.seed}
        start("sequencer", "sequencer", params=seed)
        for r in range(1, n + 1):
            start(f"planner_{r}", "planner", ["-r", "__node:=planner",
                                               "-r", f"__ns:=/robot_{r}",
                                               "-p", f"robot_id:={r}"])
        prm = {"coordination.state_file": str(out / "coordinator_state.json")}
        if args.seed is not None:
            prm["coordination.base_seed"] = args.seed
        start("coordinator", "coordinator", params=prm)
        start("markers", "markers")
        if view is not None:
            start("viewer", "viewer", params=view)
            say(live_view_note(view))
        if zenoh:
            start("zenoh_bridge", "zenoh_bridge")
        result, error = supervisor.run_mission()
    except KeyboardInterrupt:
        error = "interrupted"
        say("interrupted")
    finally:
        # the children run in their own sessions (a Ctrl-C reaches only this process):
        # stopping them must not be cut short by a second signal (bounded: ~grace + 4 s)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        say("stopping the cell ...")
        try:
            cell.stop()
        finally:
            signal.signal(signal.SIGINT, previous_int)
            signal.signal(signal.SIGTERM, previous_term)
    wall = time.monotonic() - wall0
    status = _report(out, result, error, limits, wall, env, publish_counts(out / "logs"),
                     cpu_times(out / "logs"), say, supervisor.recoveries,
                     supervisor.lost_nodes, spec=info["spec"], prediction=prediction)
    if not args.no_report and (out / "bag" / "metadata.yaml").exists():
        try:
            from truss_assembly.report import write_report

            rep = write_report(out, separation_limit_m=limits.min_separation_m)
            say(f"report: {rep.markdown}")
        except UserError as exc:
            print(f"truss-cell run: no report: {exc}", file=sys.stderr)
    return status


def _kill_spec(text: str) -> KillSpec:
    """``LABEL@S[:busy|:lost|:busy+lost]`` -> :class:`KillSpec`."""
    label, _, rest = text.partition("@")
    when, _, mode = rest.partition(":")
    try:
        t = float(when)
    except ValueError:
        t = math.nan
    modes = set(mode.split("+")) if mode else set()
    if not label or not math.isfinite(t) or t < 0 or not modes <= {"busy", "lost"}:
        raise UserError("--kill", text, "expected LABEL@SECONDS[:busy|:lost|:busy+lost]")
    return KillSpec(label, t, "busy" in modes, "lost" in modes)


def _report(out: Path, result, error: str, limits, wall: float, env, published: dict,
            cpu: dict, say, recoveries: list | None = None,
            lost_nodes: list | None = None, spec: dict | None = None,
            prediction: tuple | None = None) -> int:
    """Read the bag, check it, write ``summary.json`` and say how it went. ``prediction``
    = (ExecutionModel, depots: robot id -> (3,) m LVLH) for ``predicted_makespan_s``."""
    from truss_assembly.core import runlog

    bag = out / "bag"
    if not (bag / "metadata.yaml").exists():
        print(f"truss-cell run: failed: no bag was written ({error or 'recorder failed'}; "
              f"see {out / 'logs'})", file=sys.stderr)
        return 1
    log = runlog.read_run(bag)
    check = runlog.check_run(log, limits.min_separation_m, limits.keep_outs,
                             site_tolerance_m=limits.site_tolerance_m,
                             robot_radius_m=limits.robot_radius_m,
                             concurrent_separation_m=limits.concurrent_separation_m)
    for topic, n_pub in published.items():
        n_rec = log.topics.get(topic, 0)
        if n_rec != n_pub and not ((recoveries or lost_nodes) and n_rec >= n_pub):
            check.problems.append(f"{topic}: {n_pub} messages published, {n_rec} recorded")
    action = None
    if result is not None:
        action = {k: getattr(result, k) for k in (
            "success", "message", "struts_assembled", "struts_total", "makespan_s",
            "total_delta_v_mps", "min_separation_m", "min_obstacle_clearance_m")}
    predicted = math.nan
    if prediction is not None:
        predicted = runlog.predicted_makespan(log, *prediction)
    data = runlog.summary(log, check, wall, predicted, domain_id=int(env["ROS_DOMAIN_ID"]),
                          action_result=action, error=error,
                          min_separation_limit_m=limits.min_separation_m,
                          published=published, cpu_time_s=cpu,
                          recoveries=list(recoveries or []), lost=list(lost_nodes or []),
                          sequences=[{"sequence_id": q["sequence_id"],
                                      "assembled": len(q["assembled_strut_ids"]),
                                      "tasks": len(q["tasks"]),
                                      "assembly_time_s": q["assembly_time_s"]}
                                     for q in log.sequences],
                          cell_spec=spec or {})
    (out / "summary.json").write_text(json.dumps(data, indent=2) + "\n")
    ok = (not error and check.ok and data["struts_total"] > 0
          and data["struts_assembled"] == data["struts_total"])

    def m(x):
        return "-" if x is None else f"{x:.3f} m"
    predicted = data["predicted_makespan_s"]
    predicted = "-" if predicted is None else f"{predicted:.1f} s"
    say(f"{data['struts_assembled']}/{data['struts_total']} struts installed, makespan "
        f"{data['makespan_s']:.1f} s sim (predicted {predicted}), total dV "
        f"{data['total_delta_v_mps']:.3f} m/s, "
        f"min separation {m(data['min_separation_m'])}, min clearance "
        f"{m(data['min_obstacle_clearance_m'])}, wall {wall:.1f} s")
    for p in check.problems:
        print(f"truss-cell run: check failed: {p}", file=sys.stderr)
    if error:
        print(f"truss-cell run: failed: {error}", file=sys.stderr)
    say(f"summary: {out / 'summary.json'}  bag: {bag}")
    return 0 if ok else 1
