"""Planner node: one per robot, serves ``/robot_<i>/plan_trajectory`` (PlanTrajectory.srv).

Frame and units: target LVLH (x radial outward, y along-track, z orbit angular momentum),
states ``[x y z vx vy vz]`` in m and m/s, times in s of sim time (s since the target's
periapsis passage); impulses in m/s (LVLH).

Wraps :class:`truss_assembly.core.planning.Planner` (the paper's randomized impulsive
planner, Tables 1-4, with eqs. 12-15). One process per robot, normally in namespace
``/robot_<i>`` with parameter ``robot_id`` = i; the service name is always
``/robot_<robot_id>/plan_trajectory`` (absolute), so ``ros2 run truss_assembly planner
--ros-args -p robot_id:=2`` serves ``/robot_2/plan_trajectory`` from any namespace (a
namespace other than ``/`` or ``/robot_<robot_id>`` is refused at start).

Requests are validated first; a bad one is answered ``success = false`` with a reason and
never raises: robot id not this planner's, non-finite or out-of-range states/times
(``request.max_position_m``, ``request.max_speed_mps``), negative or too large limits
(``request.max_flight_time_s``, ``request.max_delta_v_mps``, ``request.max_time_budget_s``),
too many keep-outs/struts/keep-out samples (``request.max_keep_outs``,
``request.max_struts``, ``request.max_keep_out_samples``) or malformed keep-outs. A valid
request is planned with ``numpy.random.default_rng(seed)`` (same seed, same plan), within
the request's ``time_budget_s`` of wall time (0 = ``planner.time_budget_s``); an
infeasible one is answered ``success = false`` with the core's reason code and text
(e.g. ``budget_exhausted: ...``). ``planning_time_s`` is the wall time the node spent on
the request (validation, conversion, planning), so a client's round trip minus it is the
ROS overhead.

Threading: the service runs in a Reentrant callback group on a MultiThreadedExecutor
(4 threads), so parameter services and further requests are served while a plan runs; the
plans themselves are serialized by a lock (one CPU-bound plan at a time per robot).

Parameters: ``robot_id``; ``orbit.semi_major_axis_m``, ``orbit.eccentricity``,
``orbit.mu_m3ps2``, ``robots.radius_m`` (body radius, m), ``robots.safety_margin_m`` (m),
``robots.plume_half_angle_rad`` and ``robots.plume_length_m`` -- shared with the other
nodes (the coordinator sizes the robot keep-outs it sends with the radius and margin, see
``KeepOut.msg``; the markers draw the plume), read-only; ``planner.<field>`` for every
other field of :class:`~truss_assembly.core.planning.PlannerOptions` (same names, units
and defaults, e.g. ``planner.delta_v_max_mps``, ``planner.t_max_s``, ``planner.dt_s``,
``planner.time_budget_s``), settable at run time (a change that makes the options invalid
is refused with the options' message); ``request.*`` limits above.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.parameter import Parameter
from truss_assembly_interfaces.srv import PlanTrajectory

from truss_assembly.core.cell_config import (
    burn_limit_mps,
    check_no_shared_planner_params,
    padded_planner_options,
    uncertainty_pad,
)
from truss_assembly.core.errors import UserError
from truss_assembly.core.planning import (
    CELL_PARAMETERS,
    REASONS,
    Planner,
    PlannerOptions,
)
from truss_assembly.core.spec import OrbitSpec, RobotSpec
from truss_assembly.core.trajectory import Trajectory
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.base import (
    CellNode,
    at_least,
    non_negative,
    positive,
    run_node,
)

_SHARED_FIELDS = CELL_PARAMETERS   # PlannerOptions fields set from /**
_P = "planner."

# request sanity limits: name -> (default, description)
_LIMITS = {
    "request.max_keep_outs": (64, "keep-outs per request"),
    "request.max_keep_out_samples": (20000, "centres summed over all keep-outs"),
    "request.max_struts": (2000, "strut capsules per request"),
    "request.max_position_m": (1000.0, "m, largest |coordinate| of states/keep-outs"),
    "request.max_speed_mps": (10.0, "m/s, largest |velocity component| of states"),
    "request.max_flight_time_s": (20000.0, "s, largest max_flight_time_s accepted"),
    # builtin_interfaces/Time counts seconds in an int32: a start time near 2**31 s would
    # overflow the stamps of the answer, so requests must stay well below it.
    "request.max_start_time_s": (1.0e9, "s, largest start_time_s accepted"),
    "request.max_delta_v_mps": (10.0, "m/s, largest delta_v_max_mps accepted"),
    "request.max_time_budget_s": (60.0, "s, largest time_budget_s accepted"),
}


class PlannerNode(CellNode):
    """A robot's planner (see module docstring)."""

    def __init__(self, **kwargs):
        self._ready = False                      # declarations done: options checkable
        super().__init__("planner", **kwargs)
        self.robot_id = self.param("robot_id", 1, "robot this planner serves (from 1)",
                                   at_least(1), read_only=True)
        ns = self.get_namespace()
        if ns not in ("/", cv.robot_ns(self.robot_id)):
            raise UserError("ros parameter", "robot_id",
                            f"robot_id {self.robot_id} in namespace {ns}; expected "
                            f"{cv.robot_ns(self.robot_id)}")
        # the orbit and the robots' body, cone and Delta-V limit: the cell's specs (/**)
        self.declare_spec(OrbitSpec)
        self.declare_spec(RobotSpec)
        self.uncertainty_pad_m = uncertainty_pad(self.cell_config)
        defaults = PlannerOptions()
        check_no_shared_planner_params(self._file_params, str(self.config_path))
        # (a ROS override of such a field would be ignored silently: refuse it as well)
        check_no_shared_planner_params(getattr(self, "_parameter_overrides", {}),
                                       "ros parameter")
        self._option_names = [f.name for f in dataclasses.fields(PlannerOptions)
                              if f.name not in _SHARED_FIELDS]
        for name in self._option_names:
            self.param(_P + name, getattr(defaults, name), f"PlannerOptions.{name}")
        for name, (default, text) in _LIMITS.items():
            self.param(name, default, text, at_least(1) if isinstance(default, int)
                       else positive)
        try:
            options = self._options({})
        except ValueError as exc:
            raise UserError(str(self.config_path), "planner", str(exc)) from None
        self.debug_delay_s = self.param(
            "debug.answer_delay_s", 0.0, "s wall time added before each answer (crash "
            "tests: makes 'killed while answering' likely; 0 in normal use)",
            check=non_negative)
        self._lock = threading.Lock()
        self.planner = Planner(options)
        self._ready = True
        self.requests = 0
        self.srv = self.create_service(
            PlanTrajectory, cv.robot_topic(self.robot_id, "plan_trajectory"), self._on_plan,
            qos_profile=cv.reliable_qos(10), callback_group=ReentrantCallbackGroup())
        self.add_post_set_parameters_callback(self._after_set)
        self.get_logger().info(
            f"robot {self.robot_id}: serving {self.srv.srv_name} (dv_max "
            f"{options.delta_v_max_mps} m/s, T_max {options.t_max_s} s, dt {options.dt_s} s,"
            f" budget {options.time_budget_s} s)")

    # ------------------------------------------------------------------ options
    def _options(self, changes: dict) -> PlannerOptions:
        """PlannerOptions from the current parameters overlaid by ``changes`` (name->value)."""
        def value(pname):
            return changes[pname] if pname in changes else self.p(pname)
        kw = {f: value(p) for f, p in _SHARED_FIELDS.items()}
        kw.update({n: value(_P + n) for n in self._option_names})
        # dispersions on: body and exhaust kept the uncertainty pad farther
        options = PlannerOptions(**kw)
        # ... and no burn planned that its execution errors could carry past eq. 12
        return padded_planner_options(options, self.uncertainty_pad_m,
                                      burn_limit_mps(self.cell_config,
                                                     options.delta_v_max_mps))

    def validate_parameters(self, params: list[Parameter]) -> str | None:
        changes = {p.name: p.value for p in params
                   if p.name.startswith(_P) or p.name in _SHARED_FIELDS.values()}
        if not changes or not self._ready:
            return None
        try:
            self._options(changes)
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None

    def _after_set(self, params) -> None:
        if any(p.name.startswith(_P) for p in params):
            options = self._options({})
            with self._lock:
                self.planner = Planner(options)

    # ------------------------------------------------------------------ service
    def _on_plan(self, req: PlanTrajectory.Request, res: PlanTrajectory.Response):
        t_enter = time.perf_counter()
        self.requests += 1
        if self.debug_delay_s > 0:
            self.get_logger().info(f"plan request received (debug delay "
                                   f"{self.debug_delay_s} s)")
            time.sleep(self.debug_delay_s)
        try:
            problem, data = self._validate(req)
            if problem:
                self._fail(req, res, f"invalid_request: {problem}")
            else:
                self._plan(data, res)
        except Exception as exc:  # never let a request take the node down
            self.get_logger().error(f"plan request failed: {type(exc).__name__}: {exc}")
            self._fail(req, res, f"planner_error: {type(exc).__name__}: {exc}")
        res.planning_time_s = time.perf_counter() - t_enter
        return res

    def _plan(self, data: cv.PlanRequestData, res: PlanTrajectory.Response) -> None:
        keepouts = cv.keep_outs_to_core(data.keep_outs, data.struts)
        with self._lock:
            result = self.planner.plan(
                data.start_state, data.goal_state, t0=data.start_time_s, keepouts=keepouts,
                rng=np.random.default_rng(data.seed),
                time_budget_s=data.time_budget_s or None,
                t_max_s=data.max_flight_time_s or None,
                delta_v_max_mps=data.delta_v_max_mps or None)
        res.success = bool(result.success)
        if result.success and result.detail:      # planned, but not as asked: say why
            self.get_logger().warning(f"request seed {data.seed}: {result.detail}")
        res.reason = "" if result.success else \
            f"{result.reason}: {result.detail or REASONS.get(result.reason, result.reason)}"
        res.trajectory = cv.trajectory_msg(Trajectory.from_plan(result, self.robot_id))
        lb = float(result.lower_bound_delta_v)
        res.lower_bound_delta_v_mps = lb if math.isfinite(lb) else 0.0
        res.feasible_count = int(result.feasible_count)

    def _fail(self, req: PlanTrajectory.Request, res: PlanTrajectory.Response,
              reason: str) -> None:
        res.success = False
        res.reason = reason
        t0 = float(req.start_time_s)
        t0 = t0 if math.isfinite(t0) and 0 <= t0 <= self.p("request.max_start_time_s") else 0.0
        res.trajectory = cv.trajectory_msg(Trajectory(
            robot_id=self.robot_id, t_start_s=t0, t_end_s=t0,
            start_state=np.array(req.start_state, dtype=np.float64),
            goal_state=np.array(req.goal_state, dtype=np.float64),
            impulse_times_s=[], impulse_dv=np.zeros((0, 3)), sample_times_s=[],
            sample_states=np.zeros((0, 6)), delta_v_mps=0.0, cost_j=0.0,
            delta_v_max_used_mps=0.0))

    def _validate(self, req: PlanTrajectory.Request) -> tuple[str, cv.PlanRequestData | None]:
        """A problem with the request ("" if none) and the request as numpy."""
        lim = {k: self.p(k) for k in _LIMITS}
        if int(req.robot_id) != self.robot_id:
            return f"robot_id {req.robot_id} sent to robot {self.robot_id}'s planner", None
        for name in ("start_state", "goal_state"):
            x = np.asarray(getattr(req, name), dtype=np.float64)
            if not np.all(np.isfinite(x)):
                return f"{name} must be finite, got {x.tolist()}", None
            if np.abs(x[:3]).max() > lim["request.max_position_m"]:
                return (f"{name} position beyond {lim['request.max_position_m']} m: "
                        f"{x[:3].tolist()}"), None
            if np.abs(x[3:]).max() > lim["request.max_speed_mps"]:
                return (f"{name} velocity beyond {lim['request.max_speed_mps']} m/s: "
                        f"{x[3:].tolist()}"), None
        scalars = (("start_time_s", "request.max_start_time_s"),
                   ("max_flight_time_s", "request.max_flight_time_s"),
                   ("delta_v_max_mps", "request.max_delta_v_mps"),
                   ("time_budget_s", "request.max_time_budget_s"))
        for name, limit in scalars:
            v = float(getattr(req, name))
            hi = lim[limit] if isinstance(limit, str) else limit
            if not math.isfinite(v) or v < 0 or v > hi:
                return f"{name} must be finite, >= 0 and <= {hi}, got {v!r}", None
        t_edge_min = float(self.p(_P + "t_edge_min_s"))
        if 0 < float(req.max_flight_time_s) < t_edge_min:
            return (f"max_flight_time_s = {float(req.max_flight_time_s):g} s is below "
                    f"{_P}t_edge_min_s = {t_edge_min:g} s (the shortest arc; 0 = the "
                    f"configured {_P}t_max_s)"), None
        if len(req.keep_outs) > lim["request.max_keep_outs"]:
            return (f"{len(req.keep_outs)} keep-outs, more than request.max_keep_outs = "
                    f"{lim['request.max_keep_outs']}"), None
        samples = sum(len(k.centers) for k in req.keep_outs)
        if samples > lim["request.max_keep_out_samples"]:
            return (f"{samples} keep-out centres, more than request.max_keep_out_samples = "
                    f"{lim['request.max_keep_out_samples']}"), None
        if len(req.struts) > lim["request.max_struts"]:
            return (f"{len(req.struts)} struts, more than request.max_struts = "
                    f"{lim['request.max_struts']}"), None
        try:
            data = cv.plan_request_from_msg(req)
        except ValueError as exc:
            return str(exc), None
        box = lim["request.max_position_m"]
        for k in data.keep_outs:
            if np.abs(k.centers).max() > box or k.radius_m > box:
                return f"keep_out {k.label!r} beyond {box} m", None
        a, b, r = cv.capsules_to_arrays(data.struts)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(np.isfinite(r))
                and np.all(r >= 0)):
            return "struts must have finite end points and radii >= 0", None
        return "", data


def main(args=None) -> int:
    return run_node(lambda: PlannerNode(), args, threads=4)


if __name__ == "__main__":
    raise SystemExit(main())
