"""Shared plumbing of the cell's nodes: parameters from ``config/cell.yaml`` and ``main()``.

Parameters. Every node declares each parameter with a typed default in its ``__init__``
through :meth:`CellNode.param`. The value a parameter starts with is, in order of
precedence: a ROS override (``--params-file``, ``-p``, launch), else the value in the cell
config file (parameter ``config_file``, default :func:`core.config.default_config_path`,
i.e. ``config/cell.yaml`` -- so ``ros2 run truss_assembly planner`` works alone), else the
typed default in the code. In the config file a node's values are those of ``/**`` overlaid
by its own section, looked up as ``<name>``, ``/**/<name>`` and ``/<ns>/<name>`` (nodes in a
namespace, e.g. the planners in ``/robot_<i>``, match only the wildcard form in ROS).

Validation. Each parameter can carry a check ``(value) -> str | None`` (a problem, or None).
At start-up a bad value raises :class:`UserError` naming the file (or "ros parameter") and
the parameter; :func:`run_node` prints that one line and exits with status 2. At run time
``set_parameters`` with a bad value is rejected with the same message (and rclpy itself
rejects a value of the wrong type); parameters marked ``read_only`` cannot be changed.

Publish counts. Every publisher a :class:`CellNode` creates counts the messages it
published (:attr:`CellNode.publish_counts`, topic -> count; rclpy's own
``/parameter_events`` and ``/rosout`` are not counted); :func:`run_node` prints them as
one line ``published message counts: {json}`` (:data:`PUBLISH_COUNTS_PREFIX`) on stdout
when the node ends, so a run can compare what was published with what its bag holds, and
its process's CPU time (``cpu time s: <user + system>``, :data:`CPU_TIME_PREFIX`).
"""

from __future__ import annotations

import json
import math
import resource
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from truss_assembly.core.config import CellConfig, default_config_path, load_cell_config
from truss_assembly.core.errors import UserError
from truss_assembly.core.spec import spec_from_parameters, spec_parameters
from truss_assembly.machine import keep_freed_memory

Check = Callable[[Any], "str | None"]

PUBLISH_COUNTS_PREFIX = "published message counts: "
CPU_TIME_PREFIX = "cpu time s: "


# ----------------------------------------------------------------------------- checks
def positive(v) -> str | None:
    """Check: finite and > 0."""
    return None if _finite(v) and v > 0 else f"must be a finite number > 0, got {v!r}"


def non_negative(v) -> str | None:
    """Check: finite and >= 0."""
    return None if _finite(v) and v >= 0 else f"must be a finite number >= 0, got {v!r}"


def at_least(lo) -> Check:
    """Check: finite and >= ``lo``."""
    def check(v):
        return None if _finite(v) and v >= lo else f"must be >= {lo}, got {v!r}"
    return check


def in_range(lo, hi) -> Check:
    """Check: finite and in [lo, hi]."""
    def check(v):
        return None if _finite(v) and lo <= v <= hi else f"must be in [{lo}, {hi}], got {v!r}"
    return check


def one_of(*choices) -> Check:
    def check(v):
        return None if v in choices else f"must be one of {', '.join(map(str, choices))}, " \
                                         f"got {v!r}"
    return check


def vector(n: int | None = None, multiple_of: int | None = None) -> Check:
    """Check: a list of finite floats of length ``n`` (or a multiple of ``multiple_of``)."""
    def check(v):
        vals = list(v)
        if not all(_finite(x) for x in vals):
            return f"values must be finite, got {vals!r}"
        if n is not None and len(vals) != n:
            return f"expected {n} numbers, got {len(vals)}"
        if multiple_of is not None and len(vals) % multiple_of:
            return f"expected a multiple of {multiple_of} numbers, got {len(vals)}"
        return None
    return check


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# ----------------------------------------------------------------------------- node base
class CellNode(Node):
    """A Node whose parameters fall back to the cell config file (see module docstring)."""

    def __init__(self, node_name: str, *, namespace: str | None = None,
                 sim_time: bool | None = None, **kwargs):
        super().__init__(node_name, namespace=namespace, **kwargs)
        self.publish_counts: dict[str, int] = {}
        self._count_lock = threading.Lock()
        self._checks: dict[str, Check] = {}
        self._read_only: set[str] = set()
        self.declare_parameter(
            "config_file", "",
            ParameterDescriptor(description="cell config YAML (ros__parameters form) that "
                                            "gives every parameter not set by ROS; "
                                            "'' = config/cell.yaml", read_only=True))
        path = self.get_parameter("config_file").value or str(default_config_path())
        self.cell_config: CellConfig = load_cell_config(path)
        self.config_path = Path(path)
        self._file_params = self._params_from_file(node_name)
        if sim_time is None:
            sim_time = bool(self._file_params.get("use_sim_time", False))
            overridden = "use_sim_time" in getattr(self, "_parameter_overrides", {})
            if not overridden and self.get_parameter("use_sim_time").value != sim_time:
                self.set_parameters([Parameter("use_sim_time", value=sim_time)])
        else:  # forced (the simulator is the clock source and never uses sim time)
            self.set_parameters([Parameter("use_sim_time", value=bool(sim_time))])
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """``Node.create_publisher`` whose ``publish`` also counts (module docstring)."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if not hasattr(self, "_count_lock"):       # rclpy's own, from Node.__init__
            return pub
        name = pub.topic_name
        publish = pub.publish
        with self._count_lock:
            self.publish_counts.setdefault(name, 0)

        def counted(msg) -> None:
            publish(msg)
            with self._count_lock:
                self.publish_counts[name] += 1
        pub.publish = counted
        return pub

    def _params_from_file(self, name: str) -> dict[str, Any]:
        cfg = self.cell_config
        merged = dict(cfg.shared)
        ns = self.get_namespace().strip("/")
        for key in (name, f"**/{name}", f"{ns}/{name}" if ns else None):
            if key and key in cfg.nodes:
                merged.update(cfg.nodes[key])
        return merged

    def param(self, name: str, default: Any, description: str = "",
              check: Check | None = None, read_only: bool = False) -> Any:
        """Declare parameter ``name`` with ``default``'s type; return its start value.

        The start value comes from ROS overrides, else the config file, else ``default``.
        Raises :class:`UserError` when the value fails ``check`` or has the wrong type.
        """
        source = str(self.config_path)
        value = default
        if name in self._file_params:
            value = _coerce(source, name, self._file_params[name], default)
        descriptor = ParameterDescriptor(description=description, read_only=read_only)
        try:
            self.declare_parameter(name, value, descriptor)
        except Exception as exc:  # InvalidParameterTypeException from an override
            raise UserError("ros parameter", name, str(exc)) from None
        current = self.get_parameter(name).value
        overridden = name in getattr(self, "_parameter_overrides", {})
        if check is not None:
            problem = check(current)
            if problem:
                raise UserError("ros parameter" if overridden else source, name, problem)
            self._checks[name] = check
        if read_only:
            self._read_only.add(name)
        return current

    def p(self, name: str) -> Any:
        """Current value of a declared parameter."""
        return self.get_parameter(name).value

    def declare_spec(self, spec_class):
        """Declare the shared parameters of a :mod:`truss_assembly.core.spec` spec
        (:class:`~truss_assembly.core.spec.OrbitSpec`, :class:`~truss_assembly.core.spec.
        RobotSpec`) read-only, with the spec's defaults -- the same for every node, so a
        config that leaves one out is completed alike everywhere -- and return the spec.
        :class:`UserError` names the first field the spec refuses."""
        values = {p.name: self.param(p.name, p.default, p.description, read_only=True)
                  for p in spec_parameters(spec_class)}
        try:
            return spec_from_parameters(spec_class, values.__getitem__)
        except ValueError as exc:
            field = next((n for n in values if n.split(".")[-1] in str(exc)),
                         spec_class.PREFIX)
            overridden = field in getattr(self, "_parameter_overrides", {})
            raise UserError("ros parameter" if overridden else str(self.config_path),
                            field, str(exc)) from None

    def declare_keep_outs(self) -> list:
        """Declare the shared static keep-outs ``keep_outs.centers_m`` (x y z per sphere, m
        LVLH) and ``keep_outs.radii_m`` (body radii, m) read-only and return them as
        :class:`~truss_assembly.core.coordination.SphereKeepOut` (``[0.0]`` = none);
        :class:`UserError` for malformed lists."""
        from truss_assembly.core.geometry import sphere_keep_outs

        centres = self.param("keep_outs.centers_m", [0.0], "m LVLH, static spheres, x y z "
                             "per sphere ([] or [0.0] = none)", read_only=True)
        radii = self.param("keep_outs.radii_m", [0.0], "m, body radius of each static "
                           "sphere", read_only=True)
        try:
            return sphere_keep_outs(centres, radii)
        except ValueError as exc:
            raise UserError(str(self.config_path), "keep_outs.centers_m/radii_m",
                            str(exc)) from None

    def validate_parameters(self, params: list[Parameter]) -> str | None:
        """Node-level check of a ``set_parameters`` batch that already passed the
        per-parameter checks (e.g. building an options dataclass); a problem or None."""
        return None

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for prm in params:
            check = self._checks.get(prm.name)
            if check is not None:
                problem = check(prm.value)
                if problem:
                    return SetParametersResult(successful=False,
                                               reason=f"{prm.name}: {problem}")
        problem = self.validate_parameters(params)
        if problem:
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)


def _coerce(source: str, name: str, value: Any, default: Any) -> Any:
    """Config-file value as the type of ``default`` (int -> float allowed)."""
    def bad(expected: str):
        raise UserError(source, name, f"expected {expected}, got {type(value).__name__} "
                                      f"{value!r}")
    if isinstance(default, bool):
        return value if isinstance(value, bool) else bad("a boolean")
    if isinstance(default, int):
        return value if isinstance(value, int) and not isinstance(value, bool) \
            else bad("an integer")
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        return bad("a number")
    if isinstance(default, str):
        return value if isinstance(value, str) else bad("a string")
    if isinstance(default, list):
        if not isinstance(value, list):
            return bad("a list")
        if default and isinstance(default[0], float) or not default:
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                return [float(v) for v in value]
            return bad("a list of numbers")
        if isinstance(default[0], int):
            if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
                return list(value)
            return bad("a list of integers")
        if isinstance(default[0], str):
            if all(isinstance(v, str) for v in value):
                return list(value)
            return bad("a list of strings")
    return value


class LatestMessage:
    """The newest message of a topic, kept as raw CDR bytes and decoded on demand.

    A raw subscription (``raw=True``): a message that is never asked for is never
    deserialized -- for high-rate topics (the robots' states, one per tick per robot) of
    which a node only needs the latest sample now and then. :meth:`get` returns the
    decoded message (None before the first one); thread-safe for one writer (the
    subscription) and any number of readers.
    """

    def __init__(self, node: Node, msg_type, topic: str, qos, callback_group=None):
        self.msg_type = msg_type
        self._latest: tuple[bytes, Any] | None = None
        self.count = 0
        self.subscription = node.create_subscription(msg_type, topic, self._on_raw, qos,
                                                     raw=True, callback_group=callback_group)

    def _on_raw(self, raw: bytes) -> None:
        self._latest = (raw, None)
        self.count += 1

    def get(self):
        latest = self._latest
        if latest is None:
            return None
        raw, msg = latest
        if msg is None:
            from rclpy.serialization import deserialize_message

            msg = deserialize_message(raw, self.msg_type)
            if self._latest is latest:
                self._latest = (raw, msg)
        return msg


# ----------------------------------------------------------------------------- main
def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             threads: int = 1) -> int:
    """``main()`` of every node: init, build, spin, shut down.

    ``threads`` 1 (default): a SingleThreadedExecutor -- for nodes whose callbacks never
    block (the coordinator's mission runs in a worker thread), or block on nothing that
    needs this executor (the sequencer's replan waits for cost queries whose clients have
    an executor of their own). More: a
    MultiThreadedExecutor with that many threads, for nodes with a callback that blocks
    (a planner's CPU-bound plan, served while parameter requests go on). rclpy
    7.1.6's MultiThreadedExecutor re-checks every pending task on each wake-up, which
    costs seconds of CPU in a node woken hundreds of times a second.

    A :class:`UserError` while building the node (bad config or parameter) prints one line
    ``<exe>: error: <source>: <field>: <problem>`` and returns 2.
    """
    keep_freed_memory()                     # long-running: reuse freed numpy temporaries
    rclpy.init(args=args)
    node = None
    executor = None
    try:
        node = factory()
        executor = (SingleThreadedExecutor() if threads == 1
                    else MultiThreadedExecutor(num_threads=threads))
        executor.add_node(node)
        executor.spin()
    except UserError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT/SIGTERM shut the context down under a spinning MultiThreadedExecutor:
        # it may then fail to build its wait set (RCLError) -- a normal shutdown.
        if rclpy.ok():
            raise
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            counts = getattr(node, "publish_counts", None)
            if counts is not None:
                print(PUBLISH_COUNTS_PREFIX + json.dumps(dict(sorted(counts.items()))),
                      flush=True)
                ru = resource.getrusage(resource.RUSAGE_SELF)
                print(f"{CPU_TIME_PREFIX}{ru.ru_utime + ru.ru_stime:.3f}", flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
