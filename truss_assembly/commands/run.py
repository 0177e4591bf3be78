"""``truss-cell run``: the main job -- the whole cell as separate ROS 2 processes.

    truss-cell run [--config config/cell.yaml] [--out runs/NAME] [--seed N] [--timeout S]

1. Starts every node as its own process over DDS on loopback: ``recorder`` (writing
   ``OUT/bag/``, MCAP), ``simulator``, ``sequencer``, one ``planner`` per robot (namespace
   ``/robot_<i>``) and the ``coordinator``, each with the cell config (``--params-file`` and
   ``config_file``). The processes get an isolated ``ROS_DOMAIN_ID`` (unless the user set
   one), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ``ROS_LOG_DIR=OUT/ros_log``; their
   output goes to ``OUT/logs/<node>.log``.
2. Waits for the action server and for the recorder to be subscribed to the cell's topics,
   sends the ``ExecuteAssembly`` goal on ``/assembly/execute`` and shows the feedback
   (struts installed / total, current task, sim time).
3. Always (``finally``) stops every process it started: SIGINT, then SIGTERM, then
   SIGKILL; the recorder last, so the bag is closed with everything in it.
4. Reads the bag back (:mod:`truss_assembly.core.runlog`), checks the run from it and
   writes ``OUT/summary.json``: ``truss``, ``robots``, ``struts_total``,
   ``struts_assembled``, ``task_log`` (per strut in execution order: ``strut``, ``sve``,
   ``robot``, ``transfer_start_s``, ``arrive_s``, ``install_start_s``, ``install_end_s``,
   ``delta_v_mps``), ``min_separation_m``, ``min_obstacle_clearance_m``,
   ``total_delta_v_mps``, ``makespan_s`` (s of sim time), ``wall_time_s``, plus the
   action's result, the domain id and the checks' findings.

Exit status 0 only when every strut is installed (from the bag) and the checks pass; 1
otherwise; 2 for a bad config or output folder (one line, no traceback).
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from truss_assembly.core.config import CellConfig, default_config_path, load_cell_config
from truss_assembly.core.errors import UserError

NODE_MODULE = "truss_assembly.nodes.{}"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run the whole cell (node graph) and record it",
        description="Run the assembly cell as separate ROS 2 processes, record a bag and "
                    "write OUT/summary.json.")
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
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=handler)


class Cell:
    """The processes of one run; :meth:`stop` ends every one of them."""

    def __init__(self, out: Path, env: dict, config: Path):
        self.out, self.env, self.config = out, env, config
        self.procs: list[tuple[str, subprocess.Popen]] = []
        (out / "logs").mkdir(parents=True, exist_ok=True)

    def start(self, label: str, node: str, ros_args: list[str]) -> subprocess.Popen:
        log = open(self.out / "logs" / f"{label}.log", "wb")  # noqa: SIM115 - closed by stop
        cmd = [sys.executable, "-m", NODE_MODULE.format(node), "--ros-args",
               "--params-file", str(self.config), "-p", f"config_file:={self.config}",
               *ros_args]
        proc = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        proc._log = log  # type: ignore[attr-defined]
        self.procs.append((label, proc))
        return proc

    def dead(self) -> list[str]:
        """Labels of processes that ended (with their status)."""
        return [f"{lbl} (exit {p.returncode})" for lbl, p in self.procs if p.poll() is not None]

    def stop(self, labels_last: tuple[str, ...] = ("recorder",)) -> None:
        """SIGINT -> SIGTERM -> SIGKILL, the ``labels_last`` group after the others."""
        first = [(lbl, p) for lbl, p in self.procs if lbl not in labels_last]
        last = [(lbl, p) for lbl, p in self.procs if lbl in labels_last]
        for group, grace in ((first, 4.0), (last, 8.0)):
            _stop_group([p for _, p in group], grace)
        for _, p in self.procs:
            p._log.close()  # type: ignore[attr-defined]


def _stop_group(procs: list[subprocess.Popen], grace_s: float) -> None:
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            return
        for p in alive:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + wait_s
        while time.monotonic() < end and any(p.poll() is None for p in alive):
            time.sleep(0.02)
    for p in procs:
        try:
            p.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass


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


def _static_keep_outs(cfg: CellConfig) -> list[tuple[list[float], float]]:
    c = cfg.get("keep_outs.centers", [], node="coordinator")
    r = cfg.get("keep_outs.radii", [], node="coordinator")
    if not isinstance(c, list) or not isinstance(r, list) or len(c) != 3 * len(r):
        if (c in ([], [0.0]) and r in ([], [0.0])):
            return []
        raise UserError(cfg.path, "keep_outs.centers/radii", "need 3 numbers per sphere "
                        "and one radius each")
    if not any(r):
        return []
    return [([float(x) for x in c[3 * i:3 * i + 3]], float(r[i])) for i in range(len(r))]


def handler(args) -> int:
    wall0 = time.monotonic()
    config = Path(args.config or default_config_path()).resolve()
    cfg = load_cell_config(config)
    n = cfg.get("cell.num_robots", kind=int)
    if n < 1:
        raise UserError(config, "cell.num_robots", f"must be >= 1, got {n}")
    name = cfg.get("cell.name", "cell", kind=str)
    min_sep = cfg.get("coordination.min_separation_m", 2.0, kind=float, node="coordinator")
    keep_outs = _static_keep_outs(cfg)
    if args.timeout <= 0 or not math.isfinite(args.timeout):
        raise UserError("--timeout", "value", f"must be > 0 s, got {args.timeout}")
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

    cell = Cell(out, env, config)
    result = None
    error = ""
    try:
        cell.start("recorder", "recorder", ["-p", f"bag_path:={out / 'bag'}"])
        cell.start("simulator", "simulator", [])
        seed = [] if args.seed is None else ["-p", f"aco.seed:={args.seed}"]
        cell.start("sequencer", "sequencer", seed)
        for r in range(1, n + 1):
            cell.start(f"planner_{r}", "planner", ["-r", "__node:=planner",
                                                    "-r", f"__ns:=/robot_{r}",
                                                    "-p", f"robot_id:={r}"])
        seed = [] if args.seed is None else ["-p", f"coordination.base_seed:={args.seed}"]
        cell.start("coordinator", "coordinator", seed)
        result, error = _execute(cell, n, wall0 + args.timeout, say, args.quiet)
    except KeyboardInterrupt:
        error = "interrupted"
    finally:
        say("stopping the cell ...")
        cell.stop()
    wall = time.monotonic() - wall0
    return _report(out, result, error, min_sep, keep_outs, wall, env, say)


def _execute(cell: Cell, n: int, deadline: float, say, quiet: bool):
    """Send the goal and follow it (this process's own rclpy node)."""
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor
    from truss_assembly_interfaces.action import ExecuteAssembly

    from truss_assembly.nodes import conversions as cv

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("truss_cell_run", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        def spin_until(pred, what: str) -> bool:
            while not pred():
                dead = cell.dead()
                if dead:
                    raise RuntimeError(f"{', '.join(dead)} ended while waiting for {what} "
                                       f"(see {cell.out / 'logs'})")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"timed out waiting for {what}")
                ex.spin_once(timeout_sec=0.02)
            return True

        client = ActionClient(node, ExecuteAssembly, cv.ACTION_EXECUTE)
        spin_until(client.server_is_ready, "the coordinator's action server")
        topics = [cv.TOPIC_CLOCK, cv.TOPIC_TRUSS, cv.TOPIC_SEQUENCE, cv.TOPIC_STATUS,
                  cv.TOPIC_INSTALLED]
        for r in range(1, n + 1):
            topics += [cv.robot_topic(r, leaf) for leaf in ("odom", "state", "trajectory",
                                                             "path")]

        def recorder_ready() -> bool:
            return all(any(i.node_name == "recorder"
                           for i in node.get_subscriptions_info_by_topic(t)) for t in topics)
        spin_until(recorder_ready, "the recorder to subscribe to the cell's topics")
        state = {"last": None}

        def on_feedback(msg):
            f = msg.feedback
            t = f.current_task
            line = (f"[{f.struts_done:>3}/{f.struts_total}] task {t.index:>3}: strut "
                    f"{t.strut_id:>3} robot {t.robot_id} {f.phase:<8} t = {f.sim_time_s:8.1f} s")
            key = (f.struts_done, t.index, f.phase)
            if key != state["last"]:
                state["last"] = key
                if not quiet:
                    print("\r" + line if sys.stdout.isatty() else line,
                          end="" if sys.stdout.isatty() else "\n", flush=True)

        say("sending the ExecuteAssembly goal")
        send = client.send_goal_async(ExecuteAssembly.Goal(sequence_id=0),
                                      feedback_callback=on_feedback)
        spin_until(send.done, "the goal to be accepted")
        handle = send.result()
        if not handle.accepted:
            return None, "the coordinator rejected the goal"
        res = handle.get_result_async()
        try:
            spin_until(res.done, "the mission to finish")
        finally:
            if not quiet and sys.stdout.isatty():
                print()
        result = res.result().result
        return result, "" if result.success else result.message
    except (RuntimeError, TimeoutError) as exc:
        return None, str(exc)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _report(out: Path, result, error: str, min_sep: float, keep_outs, wall: float, env,
            say) -> int:
    from truss_assembly.core import runlog

    bag = out / "bag"
    if not (bag / "metadata.yaml").exists():
        print(f"truss-cell run: failed: no bag was written ({error or 'recorder failed'}; "
              f"see {out / 'logs'})", file=sys.stderr)
        return 1
    log = runlog.read_run(bag)
    check = runlog.check_run(log, min_sep, keep_outs)
    action = None
    if result is not None:
        action = {k: getattr(result, k) for k in (
            "success", "message", "struts_assembled", "struts_total", "makespan_s",
            "total_delta_v_mps", "min_separation_m", "min_obstacle_clearance_m")}
    data = runlog.summary(log, check, wall, domain_id=int(env["ROS_DOMAIN_ID"]),
                          action_result=action, error=error,
                          min_separation_limit_m=min_sep)
    (out / "summary.json").write_text(json.dumps(data, indent=2) + "\n")
    ok = (not error and check.ok and data["struts_total"] > 0
          and data["struts_assembled"] == data["struts_total"])
    say(f"{data['struts_assembled']}/{data['struts_total']} struts installed, makespan "
        f"{data['makespan_s']:.1f} s sim, total dV {data['total_delta_v_mps']:.3f} m/s, "
        f"min separation {data['min_separation_m']} m, min clearance "
        f"{data['min_obstacle_clearance_m']} m, wall {wall:.1f} s")
    for p in check.problems:
        print(f"truss-cell run: check failed: {p}", file=sys.stderr)
    if error:
        print(f"truss-cell run: failed: {error}", file=sys.stderr)
    say(f"summary: {out / 'summary.json'}  bag: {bag}")
    return 0 if ok else 1
