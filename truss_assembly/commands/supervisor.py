"""The processes of a ``truss-cell run`` and the supervisor that runs the mission over them.

:class:`CellProcesses` starts the cell's nodes as separate processes (one log file each)
and stops them in order. :class:`Supervisor` is ``truss-cell run``'s own rclpy node: it
starts sim time once the recorder listens, sends the ``ExecuteAssembly`` goal, follows it,
and meanwhile watches the processes' health -- a process that died is started again (at
most ``MAX_RESTARTS`` times) and counts as recovered once it serves again: a planner
answers a probe request on its service, the simulator publishes ``/clock`` again, a
restarted coordinator accepts the re-sent goal, other nodes when their process is up.
Crash tests (``--kill LABEL@S[:busy|:lost]``) are injected here too. Times are wall
seconds since the run started (``wall0``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

NODE_MODULE = "truss_assembly.nodes.{}"
MAX_RESTARTS = 3                                        # per process and run
BUSY_MARK = "plan request received"                     # planner log line (debug delay)
PROBE_RESEND_S = 1.0                                    # s before a health probe is resent


class CellProcesses:
    """The processes of one run; :meth:`stop` ends every one of them."""

    def __init__(self, out: Path, env: dict, config: Path):
        self.out, self.env, self.config = out, env, config
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.skip: frozenset[str] = frozenset()     # labels / node names started elsewhere
        self.specs: dict[str, tuple] = {}
        self.restarts: dict[str, int] = {}
        self.killed: set[int] = set()          # pids the run SIGKILLed on purpose
        (out / "logs").mkdir(parents=True, exist_ok=True)

    def log_path(self, label: str) -> Path:
        return self.out / "logs" / f"{label}.log"

    def start(self, label: str, node: str, ros_args: list[str] = (),
              params: dict | None = None) -> subprocess.Popen:
        """Start node module ``node`` as process ``label``. ``params`` (dotted name ->
        value) go into a second params file ``OUT/params/<label>.yaml`` under the node's
        own name: ROS lets a node's section of a params file win over ``-p`` overrides, so
        only a later params file overrides what the cell config sets for that node.
        Returns None (starts nothing) when ``label`` or ``node`` is in :attr:`skip`."""
        if label in self.skip or node in self.skip:
            return None
        self.specs[label] = (node, list(ros_args), dict(params or {}))
        log = open(self.log_path(label), "ab" if label in self.restarts else "wb")  # noqa: SIM115
        cmd = [sys.executable, "-m", NODE_MODULE.format(node), "--ros-args",
               "--params-file", str(self.config)]
        if params:
            import yaml

            folder = self.out / "params"
            folder.mkdir(exist_ok=True)
            path = folder / f"{label}.yaml"
            path.write_text(yaml.safe_dump({node: {"ros__parameters": dict(params)}}))
            cmd += ["--params-file", str(path)]
        cmd += ["-p", f"config_file:={self.config}", *ros_args]
        proc = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        proc._log = log  # type: ignore[attr-defined]
        self.procs = [(lbl, p) for lbl, p in self.procs if lbl != label] + [(label, proc)]
        return proc

    def proc(self, label: str) -> subprocess.Popen | None:
        return next((p for lbl, p in self.procs if lbl == label), None)

    def kill(self, label: str) -> None:
        """SIGKILL process ``label`` (crash tests)."""
        p = self.proc(label)
        if p is not None and p.poll() is None:
            self.killed.add(p.pid)
            os.kill(p.pid, signal.SIGKILL)

    def restart(self, label: str, params: dict | None = None) -> subprocess.Popen:
        """Start ``label`` again with its arguments (``params`` updated)."""
        old = self.proc(label)
        if old is not None:
            old._log.close()  # type: ignore[attr-defined]
        self.restarts[label] = self.restarts.get(label, 0) + 1
        node, ros_args, prm = self.specs[label]
        prm.update(params or {})
        return self.start(label, node, ros_args, prm)

    def dead(self) -> list[str]:
        """Labels of processes that ended (with their status)."""
        return [f"{lbl} (exit {p.returncode})" for lbl, p in self.procs if p.poll() is not None]

    def stop(self, labels_last: tuple[str, ...] = ("recorder", "zenoh_bridge")) -> None:
        """SIGINT -> SIGTERM -> SIGKILL, the ``labels_last`` group after the others (the
        recorder and the bridge get what the others published until they ended)."""
        first = [(lbl, p) for lbl, p in self.procs if lbl not in labels_last]
        last = [(lbl, p) for lbl, p in self.procs if lbl in labels_last]
        _stop_group([p for _, p in first], 4.0)
        if last and any(p.poll() is None for _, p in last):
            time.sleep(1.0)        # let the recorder and the bridge work off their queues
        _stop_group([p for _, p in last], 8.0)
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


@dataclass(frozen=True)
class KillSpec:
    """A crash test: SIGKILL process ``label`` ``after_s`` s after the goal was sent;
    ``busy``: only while it answers a request (its next ``plan request received`` log
    line, then 0.1 s); ``lost``: never restart it."""

    label: str
    after_s: float
    busy: bool = False
    lost: bool = False


@dataclass
class _Restart:
    """A process the supervisor restarted, until it serves again."""

    label: str
    died_wall_s: float                # s since the run started
    clock_ticks: int                  # /clock messages heard when it died (simulator)
    probe: object = None              # an in-flight health probe (planner)
    probe_sent_wall_s: float = 0.0    # monotonic s


class StopRequest:
    """Ctrl-C or SIGTERM as a request the run acts on where it polls (:meth:`check`, called
    by :meth:`Supervisor.spin_until` and between process starts) instead of an exception
    raised wherever Python happens to be: a ``KeyboardInterrupt`` raised inside a
    destructor (rclpy's ``Future.__del__`` runs at every spin) is printed as "Exception
    ignored" and dropped, and the run went on to its timeout (seen in a loaded CI)."""

    def __init__(self):
        self.signal_number: int | None = None
        self._raised = False

    def handler(self, signum, _frame) -> None:
        self.signal_number = signum

    def check(self) -> None:
        """``KeyboardInterrupt`` once after a signal (the stop itself then spins freely)."""
        if self.signal_number is not None and not self._raised:
            self._raised = True
            raise KeyboardInterrupt


class Supervisor:
    """``truss-cell run``'s rclpy node: starts time, sends and follows the goal, restarts
    and watches the processes (module docstring). ``run_mission()`` returns
    ``(ExecuteAssembly result or None, error or "")``; :attr:`recoveries` and
    :attr:`lost_nodes` hold what happened, for ``summary.json``."""

    def __init__(self, processes: CellProcesses, num_robots: int, deadline: float, say,
                 quiet: bool, wall0: float = 0.0, kills: list[KillSpec] = (),
                 stop: StopRequest | None = None):
        self.processes = processes
        self.stop = stop or StopRequest()
        self.num_robots = num_robots
        self.deadline = deadline
        self.say = say
        self.quiet = quiet
        self.wall0 = wall0
        self.kills = list(kills)
        self.recoveries: list[dict] = []
        self.lost_nodes: list[dict] = []
        self.supervising = False          # restarts allowed (the goal is out)
        self.goal_sent_wall: float | None = None
        self.restarting: dict[str, _Restart] = {}
        self.busy_marks: dict[str, list] = {}      # label -> [marks at the start, first seen]
        self.clock_ticks = 0
        self.coordinator_restarted = False
        self.lost_labels: set[str] = set()

    # -- health ---------------------------------------------------------------------------
    def _inject_kills(self, now: float) -> None:
        for spec in list(self.kills):
            if self.goal_sent_wall is None or now - self.goal_sent_wall < spec.after_s:
                continue
            if spec.busy:
                marks = _log_count(self.processes.log_path(spec.label), BUSY_MARK)
                first = self.busy_marks.setdefault(spec.label, [marks, None])
                if marks <= first[0]:
                    continue
                if first[1] is None:
                    first[1] = now
                if now - first[1] < 0.1:
                    continue
            self.kills.remove(spec)
            self.say(f"crash test: SIGKILL {spec.label}" + (" (for good)" if spec.lost else ""))
            if spec.lost:
                self.lost_labels.add(spec.label)
                self.lost_nodes.append({"node": spec.label,
                                        "died_wall_s": round(now - self.wall0, 3)})
            self.processes.kill(spec.label)

    def check_processes(self) -> None:
        """Crash tests due, restarts of dead processes, recoveries of restarted ones;
        RuntimeError for a process that may not die (the recorder, or out of restarts)."""
        now = time.monotonic()
        self._inject_kills(now)
        for label, p in list(self.processes.procs):
            if p.poll() is None or label in self.restarting or label in self.lost_labels:
                continue
            if not self.supervising or label == "recorder" or \
                    self.processes.restarts.get(label, 0) >= MAX_RESTARTS:
                raise RuntimeError(f"{label} (exit {p.returncode}) ended "
                                   f"(see {self.processes.out / 'logs'})")
            died = now - self.wall0
            self.say(f"{label} died (exit {p.returncode}) at {died:.2f} s: restarting it")
            self.processes.restart(label)
            self.restarting[label] = _Restart(label, died, self.clock_ticks)
            if label == "coordinator":
                self.coordinator_restarted = True
        for label, restart in list(self.restarting.items()):
            if self._serving_again(restart):
                self.mark_recovered(label)

    def _serving_again(self, restart: _Restart) -> bool:
        label = restart.label
        if label.startswith("planner_"):
            # the graph may still list the dead planner's service (no goodbye after a
            # SIGKILL): serving again = the new process answers a probe request
            return self._planner_answers(restart)
        if label == "simulator":
            return self.clock_ticks > restart.clock_ticks
        if label == "coordinator":
            return False                   # set when the re-sent goal is accepted
        return True

    def _planner_answers(self, restart: _Restart) -> bool:
        from truss_assembly_interfaces.srv import PlanTrajectory

        client = self._probe_clients.get(restart.label)
        if client is None:
            robot = int(restart.label.split("_")[1])
            from truss_assembly.nodes import conversions as cv

            client = self.node.create_client(PlanTrajectory,
                                             cv.robot_topic(robot, "plan_trajectory"))
            self._probe_clients[restart.label] = client
        probe = restart.probe
        if probe is not None and probe.done():
            return probe.result() is not None
        now = time.monotonic()
        if probe is not None and now - restart.probe_sent_wall_s > PROBE_RESEND_S:
            # sent while the graph still listed the dead process's service: lost
            client.remove_pending_request(probe)
            restart.probe = probe = None
        if probe is None and client.service_is_ready():
            # an invalid request (negative time budget) is answered at once, not planned
            restart.probe = client.call_async(PlanTrajectory.Request(time_budget_s=-1.0))
            restart.probe_sent_wall_s = now
        return False

    def mark_recovered(self, label: str) -> None:
        restart = self.restarting.pop(label, None)
        if restart is None:
            return
        t = time.monotonic() - self.wall0
        rec = {"node": label, "died_wall_s": round(restart.died_wall_s, 3),
               "recovered_wall_s": round(t, 3),
               "recovery_s": round(t - restart.died_wall_s, 3)}
        self.recoveries.append(rec)
        self.say(f"{label} recovered after {rec['recovery_s']:.2f} s")

    # -- spinning ---------------------------------------------------------------------------
    def spin_until(self, predicate, what: str, limit: float | None = None) -> bool:
        """Spin this node until ``predicate()``, watching the processes meanwhile;
        TimeoutError at the run's deadline (or ``limit``)."""
        end = self.deadline if limit is None else min(self.deadline, limit)
        while not predicate():
            self.stop.check()
            self.check_processes()
            if time.monotonic() > end:
                raise TimeoutError(f"timed out waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def set_paused(self, paused: bool) -> None:
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.msg import ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        from truss_assembly.nodes.action_goal import call_idempotent

        self.spin_until(self.sim_params.service_is_ready, "the simulator's parameter service")
        req = SetParameters.Request(parameters=[ParameterMsg(
            name="sim.paused", value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                    bool_value=bool(paused)))])
        # Setting a parameter is idempotent: ask again if an answer is lost (a response
        # sent before the service matched this client's reader is dropped by DDS).
        res = call_idempotent(self.sim_params, req, self.spin_until,
                              "the simulator to take sim.paused", timeout_s=15.0, resend_s=3.0)
        if res is None or not res.results or not res.results[0].successful:
            raise RuntimeError(f"the simulator refused sim.paused={paused}")

    # -- the mission ------------------------------------------------------------------------
    def run_mission(self):
        """Start time, send the goal and follow it to its result (module docstring)."""
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock as ClockMsg

        from truss_assembly.nodes import conversions as cv

        ctx = rclpy.Context()
        # rclpy's own SIGINT handler would only shut this context down (the mission went
        # on and Ctrl-C seemed ignored): keep Python's KeyboardInterrupt, handled by the run
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("truss_cell_run", context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.sim_params = self.node.create_client(SetParameters, "/simulator/set_parameters")
        self._probe_clients: dict[str, object] = {}

        def on_clock(_msg):
            self.clock_ticks += 1
        self.node.create_subscription(ClockMsg, cv.TOPIC_CLOCK, on_clock, cv.clock_qos())
        running = False
        try:
            self._wait_for_the_cell()
            self.set_paused(False)
            running = True
            return self._follow_goal()
        except (RuntimeError, TimeoutError) as exc:
            return None, str(exc)
        finally:
            if running:                    # stop time, then let the last messages arrive
                try:
                    self.set_paused(True)
                    drain = time.monotonic() + 0.5
                    while time.monotonic() < drain:
                        self.executor.spin_once(timeout_sec=0.02)
                except (RuntimeError, TimeoutError):
                    pass
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=ctx)

    def _wait_for_the_cell(self) -> None:
        from rclpy.action import ActionClient
        from truss_assembly_interfaces.action import ExecuteAssembly

        from truss_assembly.commands.run import cell_topics
        from truss_assembly.nodes import conversions as cv

        self.action_client = ActionClient(self.node, ExecuteAssembly, cv.ACTION_EXECUTE)
        self.spin_until(self.action_client.server_is_ready, "the coordinator's action server")
        topics = cell_topics(self.num_robots)

        listeners = {"recorder": topics}
        if self.processes.proc("viewer") is not None:  # the live view: the run from its start
            from truss_assembly.nodes.viewer import viewer_topics
            listeners["viewer"] = list(viewer_topics(self.num_robots))

        def recorder_ready() -> bool:
            return all(any(i.node_name == name
                           for i in self.node.get_subscriptions_info_by_topic(t))
                       for name, wanted in listeners.items() for t in wanted)
        self.spin_until(recorder_ready, "the recorder to subscribe to the cell's topics")
        settle = time.monotonic() + 0.3          # let every publisher match the recorder
        self.spin_until(lambda: time.monotonic() > settle, "discovery to settle")

    def _follow_goal(self):
        from truss_assembly_interfaces.action import ExecuteAssembly

        from truss_assembly.nodes import conversions as cv
        from truss_assembly.nodes.action_goal import GoalRejected, ReliableGoal

        progress = _ProgressLine(self.quiet)
        goal = ReliableGoal(self.node, self.action_client, cv.ACTION_EXECUTE)

        def send_goal() -> None:
            # Re-sent under one UUID until answered: a response lost to discovery (the
            # goal runs, its acceptance never arrives) neither hangs nor doubles the run.
            try:
                goal.send(ExecuteAssembly.Goal(sequence_id=0), self.spin_until,
                          feedback_callback=progress.on_feedback)
            except GoalRejected:
                raise RuntimeError("the coordinator rejected the goal") from None

        self.say("sending the ExecuteAssembly goal")
        send_goal()
        self.goal_sent_wall = time.monotonic()
        self.supervising = True
        try:
            while True:
                self.spin_until(lambda: goal.result_done() or self.coordinator_restarted,
                                "the mission to finish")
                if goal.result_done():
                    break
                self.coordinator_restarted = False       # the goal died with it: again
                self.spin_until(self.action_client.server_is_ready,
                                "the restarted coordinator")
                self.say("sending the ExecuteAssembly goal again (coordinator restarted)")
                send_goal()
                self.mark_recovered("coordinator")
        finally:
            progress.end()
        self.supervising = False
        result = goal.result().result
        return result, "" if result.success else result.message


class _ProgressLine:
    """The feedback as one line per change (rewritten in place on a terminal)."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.last = None

    def on_feedback(self, msg) -> None:
        f = msg.feedback
        t = f.current_task
        key = (f.struts_done, t.index, f.phase)
        if key == self.last or self.quiet:
            return
        self.last = key
        line = (f"[{f.struts_done:>3}/{f.struts_total}] task {t.index:>3}: strut "
                f"{t.strut_id:>3} robot {t.robot_id} {f.phase:<8} t = {f.sim_time_s:8.1f} s")
        print("\r" + line if sys.stdout.isatty() else line,
              end="" if sys.stdout.isatty() else "\n", flush=True)

    def end(self) -> None:
        if not self.quiet and sys.stdout.isatty():
            print()


def _log_count(path: Path, mark: str) -> int:
    try:
        return path.read_text(errors="replace").count(mark)
    except OSError:
        return 0
