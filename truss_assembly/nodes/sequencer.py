"""Sequencer node: the truss model and the mission sequence (paper section 3).

Frame and units: target LVLH (x radial outward, y along-track, z orbit angular momentum),
m; sequence times in s from the sequence start (the core's time model); header stamps in
s of sim time.

At start it loads the truss file (``cell.truss_file``, relative to the config file's
folder) with :func:`truss_assembly.core.truss.load_truss`, places it in LVLH
(structure frame + ``cell.truss_origin_m`` = LVLH) and publishes it on ``/truss/model``
(Truss: nodes, struts, install sites from the core's ``Truss.strut_sites()``, SVEs with
their crew sizes, the crew table). Then, in a worker thread so the node is responsive at
once, it runs :class:`truss_assembly.core.sequencing.Sequencer` (``sequencer.solver``,
default the paper's ACO, eqs. 2-7) for robots ``1..cell.num_robots`` starting at their
depots (``robots.depot_positions_m``) and publishes the MissionSequence on
``/assembly/sequence`` (sequence_id 1). Both topics are latched (reliable, transient
local, depth 1): late joiners get the last message.

Service ``/assembly/replan`` (ReplanSequence): robots available from now on (empty: the
current set; each needs a depot entry), struts already installed (not re-planned),
solver ("" = configured) and seed (0 = ``aco.seed``). Each robot starts from its latest
``/robot_<i>/state`` position when one was received (else its depot), free now. The new
sequence gets the next sequence_id, is published on ``/assembly/sequence`` and returned.
The time model follows the cell file's ``coordination.strategy`` (and
``coordination.concurrent_separation_m``: the coordinator's section, one source).
The answer's message and the node's log give each sequence's predicted makespan too
(:class:`~truss_assembly.core.sequencing.execution.ExecutionModel` of the config file's
planner and coordinator sections; MissionSequence has no field for it).
Bad requests (unknown robot or strut, unknown solver, a solver error) answer
``success = false`` with the reason; nothing is published then.

Parameters: ``cell.truss_file``, ``cell.truss_origin_m``, ``cell.num_robots``,
``robots.depot_positions_m``, ``crew.<sve type>`` (tetrahedron, pyramid, octahedron),
``aco.<AcoOptions field>`` and ``aco.seed``, ``time.<TimeModel field>`` (install time,
crew/direction change gaps, transfer speed estimate), ``sequencer.solver``,
``sequencer.transfer_costs`` ("distance": the time model's distance estimate; "planner":
every move's flight time planned by the robots' planners -- see :meth:`_planner_costs`),
``sequencer.cost_time_budget_s``, ``sequencer.cost_timeout_s``,
``sequencer.cost_in_flight``, ``sequencer.cost_wait_s`` (how long a costing waits for the
planners' services to come up, all together; the moves of robots whose planner is not up
then are planned by the others), ``sequencer.sites`` (``static``: every strut at
``Truss.strut_sites()``; ``access``: the access-aware sites of the sequence's installation
order, :mod:`truss_assembly.core.access`, with ``access.<AccessOptions field>`` and the
robots' exhaust cone ``robots.plume_length_m`` / ``robots.plume_half_angle_rad`` -- the
truss model is then republished with those sites before each sequence, so the simulator
checks installs against the sites the tasks name). The ACO,
time and crew parameters can be changed at run time (used by the next replan; a change
the core options refuse is refused with their message).

Threading: the node spins one executor thread, which a replan occupies while it runs
(solving and, with planner costs, waiting for the cost queries); the planners' clients are
on a helper node, ``<name>_plan_client`` in the same namespace, spun by its own
single-threaded executor in a thread, so their answers arrive meanwhile.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from truss_assembly_interfaces.msg import MissionSequence, RobotState, Truss
from truss_assembly_interfaces.srv import PlanTrajectory, ReplanSequence

from truss_assembly.core.cell_config import (
    checked_coordination_options,
    coordination_strategy,
    execution_model,
)
from truss_assembly.core.errors import UserError
from truss_assembly.core.sequencing import (
    SITE_POLICIES,
    SOLVERS,
    AccessOptions,
    AcoOptions,
    DistanceTransferCost,
    PairwiseTransferCost,
    RobotFleet,
    Sequencer,
    SequencerOptions,
    TimeModel,
)
from truss_assembly.core.spec import RobotSpec
from truss_assembly.core.truss import SVE_TYPES, load_truss
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.base import (
    CellNode,
    LatestMessage,
    at_least,
    one_of,
    positive,
    run_node,
    vector,
)

#: AccessOptions fields set from the robots' shared spec (/**), not ``access.*``
_ACCESS_SHARED = ("plume_length_m", "plume_half_angle_rad", "park_after_installs")
_CREW_DEFAULTS = {"tetrahedron": 2, "pyramid": 3, "octahedron": 4}


class SequencerNode(CellNode):
    """The sequencer (see module docstring)."""

    def __init__(self, **kwargs):
        self._ready = False
        super().__init__("sequencer", **kwargs)
        truss_file = self.param("cell.truss_file", "trusses/paper_case.yaml",
                                "truss YAML, relative to the config file's folder",
                                read_only=True)
        origin = self.param("cell.truss_origin_m", [0.0, 0.0, 0.0],
                            "m, LVLH position of the truss file's origin", vector(3),
                            read_only=True)
        n = self.param("cell.num_robots", 3, "robots in the cell", at_least(1),
                       read_only=True)
        depots = self.param("robots.depot_positions_m", [0.0, -10.0, 0.0],
                            "m, LVLH depot of each robot (x, y, z per robot)",
                            vector(multiple_of=3), read_only=True)
        for typ in SVE_TYPES:
            self.param(f"crew.{typ}", _CREW_DEFAULTS.get(typ, 2),
                       f"robots a {typ} SVE needs", at_least(1))
        aco, tm = AcoOptions(), TimeModel()
        self._aco_names = [f.name for f in dataclasses.fields(AcoOptions)]
        self._time_names = [f.name for f in dataclasses.fields(TimeModel)]
        for name in self._aco_names:
            self.param(f"aco.{name}", getattr(aco, name), f"AcoOptions.{name}")
        self.param("aco.seed", 1, "seed of the solver's numpy Generator", at_least(0))
        for name in self._time_names:
            self.param(f"time.{name}", float(getattr(tm, name)), f"TimeModel.{name} (SI)")
        self.param("sequencer.solver", "aco", "aco, exact, greedy, random or disassembly",
                   one_of(*SOLVERS))
        self.param("sequencer.transfers_via_depot", False,
                   "every move from a site goes through the robot's depot (a coordinator "
                   "that parks after each installation)")
        self.param("sequencer.transfer_costs", "distance",
                   "distance (time-model estimate) or planner (flight times planned by the "
                   "robots' planners)", one_of("distance", "planner"))
        self.param("sequencer.cost_time_budget_s", 0.2, "s of planner wall time per cost query",
                   positive)
        self.param("sequencer.cost_timeout_s", 120.0, "s of wall time for all cost queries",
                   positive)
        self.param("sequencer.cost_in_flight", 3, "cost queries in flight per planner",
                   at_least(1))
        self.param("sequencer.cost_wait_s", 5.0,
                   "s of wall time to wait for the planners' services before the cost "
                   "queries (all planners together)", positive)
        self.param("sequencer.sites", "static",
                   "install sites: static (Truss.strut_sites) or access (access-aware "
                   "sites of the sequence's installation order, core/access.py)",
                   one_of(*SITE_POLICIES), read_only=True)
        acc = AccessOptions()
        # the exhaust cone is the robots' (one source, /**): not an access.* parameter
        self._access_names = [f.name for f in dataclasses.fields(AccessOptions)
                              if f.name not in _ACCESS_SHARED]
        for name in self._access_names:
            self.param(f"access.{name}", getattr(acc, name), f"AccessOptions.{name} (SI)")
        # (access sites: plume-free ways in and out with the robots' cone)
        self.robot = self.declare_spec(RobotSpec)
        if (self.p("sequencer.sites") == "access"
                and self.p("sequencer.transfer_costs") == "planner"):
            raise UserError(str(self.config_path), "sequencer.sites",
                            "access sites need sequencer.transfer_costs: distance (planner "
                            "costs are planned between the static sites)")
        try:
            self._options({})
        except ValueError as exc:
            raise UserError(str(self.config_path), "sequencer", str(exc)) from None

        self.origin = np.asarray(origin, dtype=np.float64)
        self.depots = np.asarray(depots, dtype=np.float64).reshape(-1, 3)
        if len(self.depots) < n:
            raise UserError(str(self.config_path), "robots.depot_positions_m",
                            f"{len(self.depots)} depots for cell.num_robots = {n}")
        path = self.cell_config.resolve(truss_file)
        self.truss = load_truss(path)                      # UserError names file and field
        self.truss_data = cv.truss_data_from_core(self.truss, self.origin, self._crew(),
                                                  stamp_s=self._now())
        self.robot_ids = list(range(1, n + 1))
        self.positions: dict[int, np.ndarray] = {}        # latest LVLH position per robot
        self.sequence_id = 0
        self.sequence: cv.SequenceData | None = None
        self._solve_lock = threading.Lock()

        latched = cv.latched_qos()
        self.pub_truss = self.create_publisher(Truss, cv.TOPIC_TRUSS, latched)
        self.pub_sequence = self.create_publisher(MissionSequence, cv.TOPIC_SEQUENCE, latched)
        states = MutuallyExclusiveCallbackGroup()
        self.states = {r: LatestMessage(self, RobotState, cv.robot_topic(r, "state"),
                                         cv.reliable_qos(10), callback_group=states)
                        for r in range(1, len(self.depots) + 1)}
        # The planners' clients live on a helper node spun by its own single-threaded
        # executor in a thread, so that a replan -- a service callback that may wait for
        # cost queries (sequencer.transfer_costs: planner, settable at run time) -- can
        # block this node's executor, which therefore needs one thread only. (rclpy 7.1.6's
        # MultiThreadedExecutor re-sees a ready subscription until a worker has taken it:
        # with ~1,500 state and clock messages per paper-case run the sequencer spent 4.4-6.3 s
        # of CPU with 4 threads, 5.2-6.1 s with 2, 1.7-2.3 s with one; bench/cell_run.py.)
        # The helper ignores the process's global ROS arguments (a node-name remap meant for
        # the sequencer would otherwise name it too); it takes the sequencer's namespace.
        self._cost_node = Node(f"{self.get_name()}_plan_client", namespace=self.get_namespace(),
                               context=self.context, use_global_arguments=False,
                               enable_rosout=False, start_parameter_services=False)
        self.plan_clients = {r: self._cost_node.create_client(
                                 PlanTrajectory, cv.robot_topic(r, "plan_trajectory"))
                             for r in range(1, len(self.depots) + 1)}
        self._cost_executor = SingleThreadedExecutor(context=self.context)
        self._cost_executor.add_node(self._cost_node)
        self._cost_thread = threading.Thread(target=self._spin_costs, daemon=True,
                                             name="sequencer-plan-clients")
        self._cost_thread.start()
        self.last_cost_report = ""
        # the execution model of the cell file (its planners' and coordinator's sections):
        # every sequence's predicted makespan, logged and in the replan's answer (the
        # message has no field for it); None when those sections do not give one
        try:
            self.execution_model = execution_model(self.cell_config)
        except (UserError, ValueError, TypeError) as exc:
            self.execution_model = None
            self.get_logger().warning(f"no predicted makespans: {exc}")
        self.last_predicted_s = math.nan
        # the assembly strategy the coordinator enforces (its coordination.strategy and
        # concurrent_separation_m in the cell file: one source), so the time model and the
        # solver's objective are that rule's
        try:
            self.strategy = coordination_strategy(self.cell_config)
        except UserError as exc:
            self.strategy = (SequencerOptions.strategy, SequencerOptions.concurrent_separation_m)
            self.get_logger().warning(f"serial time model: {exc}")
        # whether robots fly home after installing (its coordination.park_after_installs):
        # the access judge's hold -- a parked robot holds one installation, not until its next
        try:
            self.park_after_installs = int(
                checked_coordination_options(self.cell_config).park_after_installs)
        except UserError:
            self.park_after_installs = AccessOptions.park_after_installs
        self.srv = self.create_service(ReplanSequence, cv.SERVICE_REPLAN, self._on_replan,
                                       qos_profile=cv.reliable_qos(10),
                                       callback_group=ReentrantCallbackGroup())
        self.pub_truss.publish(cv.truss_msg(self.truss_data))
        self._ready = True
        self.get_logger().info(
            f"truss {self.truss.name!r} ({self.truss.n_struts} struts, {self.truss.n_sves} "
            f"SVEs) from {path} at {self.origin.tolist()} m; sequencing for robots "
            f"{self.robot_ids}")
        self.initial = threading.Thread(target=self._initial_sequence, daemon=True,
                                        name="sequencer-initial")
        self.initial.start()

    def _spin_costs(self) -> None:
        try:
            self._cost_executor.spin()
        except Exception as exc:
            # the context shut down under it (a normal end, as in run_node), else say so:
            # cost queries would then wait for their timeout and fall back to distances
            if self.context.ok():
                self.get_logger().error(f"plan clients' executor stopped: {exc!r}")

    def destroy_node(self):
        """Stop the plan clients' executor and node, then this node."""
        ex = getattr(self, "_cost_executor", None)
        if ex is not None:
            ex.shutdown(timeout_sec=1.0)
            self._cost_thread.join(timeout=2.0)
            self._cost_node.destroy_node()
            self._cost_executor = None
        return super().destroy_node()

    # ------------------------------------------------------------------ options
    def _crew(self, changes: dict | None = None) -> dict[str, int]:
        changes = changes or {}
        return {t: int(changes.get(f"crew.{t}", self.p(f"crew.{t}"))) for t in SVE_TYPES}

    def _options(self, changes: dict) -> SequencerOptions:
        def value(name):
            return changes[name] if name in changes else self.p(name)
        aco = AcoOptions(**{n: value(f"aco.{n}") for n in self._aco_names})
        tm = TimeModel(**{n: value(f"time.{n}") for n in self._time_names})
        strategy, separation = getattr(self, "strategy", (SequencerOptions.strategy,
                                                          SequencerOptions.concurrent_separation_m))
        return SequencerOptions(crew=self._crew(changes), time=tm, aco=aco, strategy=strategy,
                                concurrent_separation_m=separation,
                                transfers_via_start=bool(self.p("sequencer.transfers_via_depot")))

    def validate_parameters(self, params: list[Parameter]) -> str | None:
        if not self._ready:
            return None
        changes = {p.name: p.value for p in params
                   if p.name.split(".")[0] in ("aco", "time", "crew", "access")}
        if not changes:
            return None
        try:
            self._options(changes)
            self._access_options(changes)
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None

    def _now(self) -> float:
        return max(self.get_clock().now().nanoseconds * 1e-9, 0.0)

    # ------------------------------------------------------------------ solving
    def _initial_sequence(self) -> None:
        try:
            seq = self.solve(self.robot_ids, [], "", 0)
            self.get_logger().info(
                f"sequence {seq.sequence_id}: {seq.solver}, {len(seq.tasks)} tasks, "
                f"assembly time {seq.assembly_time_s:.1f} s, predicted makespan "
                f"{self.last_predicted_s:.1f} s, SVEs {' '.join(seq.sve_order)} "
                f"({seq.runtime_s:.2f} s)")
        except Exception as exc:  # keep serving: a replan may succeed
            self.get_logger().error(f"initial sequence failed: {exc}")

    def solve(self, robot_ids: list[int], assembled: list[int], solver: str,
              seed: int) -> cv.SequenceData:
        """Run the core sequencer and publish the result (ValueError on bad input)."""
        solver = solver or self.p("sequencer.solver")
        if solver not in SOLVERS:
            raise ValueError(f"solver {solver!r}: one of {', '.join(SOLVERS)}")
        seed = int(seed) or int(self.p("aco.seed"))
        ids = sorted({int(r) for r in robot_ids})
        if not ids:
            raise ValueError("no robots")
        bad = [r for r in ids if not 1 <= r <= len(self.depots)]
        if bad:
            raise ValueError(f"robots {bad}: no depot in robots.depot_positions_m "
                             f"(robots 1..{len(self.depots)})")
        known = set(int(s) for s in self.truss.strut_ids)
        unknown = sorted(set(int(s) for s in assembled) - known)
        if unknown:
            raise ValueError(f"assembled struts {unknown}: not in truss {self.truss.name!r}")
        self._update_positions()
        start = np.array([self.positions.get(r, self.depots[r - 1]) for r in ids])
        with self._solve_lock:
            options = self._options({})
            cost = None
            if self.p("sequencer.transfer_costs") == "planner":
                cost = self._planner_costs(ids, start, options, seed)
            policy = self.p("sequencer.sites")
            starts = dict(zip(ids, start - self.origin))
            key = None if self.execution_model is None else \
                self.execution_model.makespan_key(starts, self.origin, truss=self.truss)
            result = Sequencer(options).solve(
                self.truss, RobotFleet.at(start - self.origin, ids=ids), solver=solver,
                rng=np.random.default_rng(seed), cost=cost, assembled=list(assembled),
                seed=seed, sites=policy, access=self._access_options(), tie_break=key)
            if policy == "access":
                self._publish_sites(result)
            self.last_predicted_s = math.nan if key is None else key(result)
            self.sequence_id += 1
            seq = cv.sequence_data_from_core(result, self.sequence_id, self.truss.name, ids,
                                             assembled, self.origin, self._now())
            self.robot_ids = ids
            self.sequence = seq
            self.pub_sequence.publish(cv.sequence_msg(seq))
        return seq

    def _access_options(self, changes: dict | None = None) -> AccessOptions:
        """AccessOptions from the ``access.*`` parameters (``changes`` overlaid: a
        parameter update being validated) and the robots' shared exhaust cone."""
        changes = changes or {}
        return AccessOptions(**{n: changes.get(f"access.{n}", self.p(f"access.{n}"))
                                for n in self._access_names},
                             plume_length_m=self.robot.plume_length_m,
                             plume_half_angle_rad=self.robot.plume_half_angle_rad,
                             park_after_installs=getattr(self, "park_after_installs", 0))

    def _publish_sites(self, result) -> None:
        """Access sites: the struts of ``result`` get its tasks' sites (m, structure frame
        -> LVLH) in the truss model, republished (latched) before the sequence, so the
        simulator's site check and the markers use the points the tasks name."""
        sites = np.array(self.truss_data.strut_sites, dtype=np.float64)
        for t in result.tasks:
            sites[self.truss_data.strut_row(t.strut_id)] = np.asarray(t.site) + self.origin
        self.truss_data = dataclasses.replace(self.truss_data, strut_sites=sites,
                                              stamp_s=self._now())
        self.pub_truss.publish(cv.truss_msg(self.truss_data))

    def _planner_costs(self, ids: list[int], start_lvlh: np.ndarray,
                       options: SequencerOptions, seed: int) -> PairwiseTransferCost:
        """Transfer times from the planners (the two planning levels coupled; an extension,
        the paper does not do it).

        Sites as in the core's SiteTable: strut sites (index < S), then each robot's start.
        Every move the time model can ask for -- robot k's start to any strut site, any
        strut site to another -- is planned once, at rest to at rest, at the current sim
        time, with no keep-outs, by robot k's planner (strut-to-strut moves spread over
        the planners; the dynamics are the same for every robot), all requests in flight
        at once (``sequencer.cost_in_flight`` per planner). Cost (s) =
        ``time.transfer_overhead_s`` + the planned flight time; a move that cannot be
        planned in time falls back to the distance estimate (counted in the log).
        """
        S = len(self.truss_data.strut_ids)
        xyz = np.vstack([self.truss_data.strut_sites, start_lvlh])
        jobs = [(S + k, b, r) for k, r in enumerate(ids) for b in range(S)]
        jobs += [(a, b, ids[(a * S + b) % len(ids)]) for a in range(S) for b in range(S)
                 if a != b]
        avail = self._ready_planners(ids, float(self.p("sequencer.cost_wait_s")))
        table: dict[tuple[int, int], float] = {}
        failed = 0
        t_wall = time.monotonic()
        if avail:
            table, failed = self._query_costs(jobs, xyz, avail, seed)
        tm = options.time
        fallback = DistanceTransferCost(tm.robot_speed_mps, tm.transfer_overhead_s)
        self.last_cost_report = (f"planner costs: {len(table)} of {len(jobs)} moves planned "
                                 f"by robots {avail} in {time.monotonic() - t_wall:.1f} s, "
                                 f"{len(jobs) - len(table)} by distance estimate "
                                 f"({failed} plans failed)")
        self.get_logger().info(self.last_cost_report)

        def fn(robot_id, a, b, sites):
            v = table.get((a, b))
            if v is None:
                return float(fallback(np.array([0]), np.array([a]), np.array([b]), sites)[0])
            return tm.transfer_overhead_s + v
        return PairwiseTransferCost(fn)

    def _ready_planners(self, ids: list[int], wait_s: float) -> list[int]:
        """The robots of ``ids`` whose planner service is up, after waiting up to ``wait_s``
        (s of wall time) for all of them together: one planner still starting (the cell's
        processes come up in any order) does not cost a timeout per planner, and one that
        is late but within the wait is used rather than left out of the whole costing."""
        deadline = time.monotonic() + wait_s
        while True:
            ready = [r for r in ids if self.plan_clients[r].service_is_ready()]
            if len(ready) == len(ids) or time.monotonic() >= deadline:
                return ready
            time.sleep(0.05)                        # (discovery updates arrive meanwhile)

    def _query_costs(self, jobs, xyz, planners, seed) -> tuple[dict, int]:
        """Flight times (s) of the moves ``jobs`` [(from, to, robot)], asynchronously."""
        done = threading.Condition()
        table: dict[tuple[int, int], float] = {}
        state = {"failed": 0, "pending": 0}
        per = int(self.p("sequencer.cost_in_flight"))
        queue = {r: [] for r in planners}
        for i, (a, b, r) in enumerate(jobs):
            queue[r if r in queue else planners[i % len(planners)]].append((a, b))
        busy = {r: 0 for r in planners}
        t0 = self._now()
        deadline = time.monotonic() + float(self.p("sequencer.cost_timeout_s"))

        def finished(fut, key, r):
            with done:
                busy[r] -= 1
                state["pending"] -= 1
                res = fut.result() if not fut.cancelled() and fut.exception() is None else None
                if res is not None and res.success and math.isfinite(res.trajectory.flight_time_s):
                    table[key] = float(res.trajectory.flight_time_s)
                else:
                    state["failed"] += 1
                done.notify_all()

        with done:
            while time.monotonic() < deadline:
                for r in planners:
                    while queue[r] and busy[r] < per:
                        a, b = queue[r].pop()
                        req = cv.plan_request(cv.PlanRequestData(
                            robot_id=r, start_state=np.r_[xyz[a], 0.0, 0.0, 0.0],
                            goal_state=np.r_[xyz[b], 0.0, 0.0, 0.0], start_time_s=t0,
                            time_budget_s=float(self.p("sequencer.cost_time_budget_s")),
                            seed=seed + a * len(xyz) + b))
                        fut = self.plan_clients[r].call_async(req)
                        busy[r] += 1
                        state["pending"] += 1
                        fut.add_done_callback(lambda f, k=(a, b), q=r: finished(f, k, q))
                if state["pending"] == 0 and not any(queue.values()):
                    break
                done.wait(timeout=0.5)
        return table, state["failed"]

    # ------------------------------------------------------------------ callbacks
    def _update_positions(self) -> None:
        """Latest ``/robot_<i>/state`` positions into :attr:`positions` (decoded only now)."""
        for r, latest in self.states.items():
            msg = latest.get()
            if msg is not None:
                pos = np.asarray(msg.state, dtype=np.float64)[:3]
                if np.all(np.isfinite(pos)):
                    self.positions[r] = pos.copy()

    def _on_replan(self, req: ReplanSequence.Request, res: ReplanSequence.Response):
        try:
            ids = list(req.robot_ids) or list(self.robot_ids)
            seq = self.solve(ids, list(req.assembled_strut_ids), req.solver, req.seed)
            res.success = True
            res.sequence = cv.sequence_msg(seq)
            res.message = (f"sequence {seq.sequence_id}: {seq.solver} seed {seq.seed}, "
                           f"{len(seq.tasks)} tasks for robots {seq.robot_ids}, assembly time "
                           f"{seq.assembly_time_s:.1f} s, predicted makespan "
                           f"{self.last_predicted_s:.1f} s")
            if self.p("sequencer.transfer_costs") == "planner":
                res.message += f"; {self.last_cost_report}"
        except Exception as exc:  # bad request or solver error: answer, never raise
            res.success = False
            res.message = f"{type(exc).__name__}: {exc}" if not isinstance(exc, ValueError) \
                else str(exc)
            self.get_logger().warning(f"replan refused: {res.message}")
        return res


def main(args=None) -> int:
    # one thread: the replan may block it (the plan clients have their own executor)
    return run_node(lambda: SequencerNode(), args)


if __name__ == "__main__":
    raise SystemExit(main())
