"""Options of the serial-strategy scheduler and the cell parameters they are read from.

SI units (m, s); sim time. Defaults are those a ROS cell needs (lead time, turnaround,
keep-out horizon) and the robots' from core/spec.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from truss_assembly.core.spec import DEFAULT_ROBOT

#: assembly strategies of :class:`CoordinationOptions`
STRATEGIES = ("serial", "concurrent")


# -------------------------------------------------------------------------- scheduling
@dataclass(frozen=True)
class CoordinationOptions:
    """Options of the serial-strategy scheduler (SI units, sim time).

    min_separation_m: smallest allowed distance between two robots' centres (m); at
        least ``2 robot_radius_m``.
    robot_radius_m: radius of every robot's body (m; ``robots.radius_m`` of the cell
        config, the same value the planners use); the verification keeps the body out of
        static keep-outs and struts.
    safety_margin_m: the planners' extra keep-out margin (m; ``robots.safety_margin_m``).
        Robot keep-outs are sent with radius ``min_separation_m - robot_radius_m -
        safety_margin_m + keep_out_pad_m`` (module docstring).
    keep_out_pad_m: added to the robot keep-outs sent to the planner (m), so that the
        planner's own sampled check leaves margin above the exact separation check.
    clearance_tolerance_m: a plan whose robot body comes closer than ``-tolerance`` to a
        static keep-out or strut surface is rejected (m; the planner pads, this only
        absorbs rounding).
    standby_distances_m: distances (m) from the goal site of the standby points tried
        when a holding robot has to make room (beyond ``min_separation_m``: each value is
        added to it).
    arrival_tolerance_m: a plan must start and end within this distance of the request (m).
    replan_seeds: planner attempts (different seeds) per departure time.
    delay_step_s / max_delays: departure delays tried after the seeds fail (s, count).
    keep_out_horizon_s: how far beyond the departure other robots' tracks are sent as
        moving keep-outs (s); they hold their end centre after it.
    lead_time_s: smallest gap between "now" and a departure (s; ROS: covers planning and
        command latency).
    turnaround_s: smallest time between a robot's installation end or arrival and its
        next departure (s; releasing the strut, settling -- and it keeps a simulator from
        seeing a departure burn at the instant of an installation end or an arrival: a
        simulator that takes one transfer at a time needs that gap to accept the next).
    base_seed: seed of the first planner request; each request gets a distinct seed.
    plume_half_angle_rad / plume_length_m: exhaust sector of a burn (eq. 14; rad, m; a
        length of 0 turns the robot-robot plume check off; a plume must stay
        ``robot_radius_m`` away from another robot's centre).
    time_budget_max_s: a request whose planner ran out of time is tried again with twice
        the budget, up to this (s; at most ``time_budget_s`` = no growth).
    time_budget_s / max_flight_time_s / delta_v_max_mps: passed to the planner (0 =
        planner's configured value).
    park_after_installs: a robot whose next installation comes this many installations
        or more after the one it just made (or that has none left) flies back to its depot
        right after it, instead of holding inside the growing structure where later struts
        close it in and where it is in the others' way (0 = never: it holds, the paper's
        behaviour). A depot trip that finds no verified plan is skipped (it holds).
    park_lead_s: a robot leaving its depot departs no earlier than this long (s) before
        its installation can start at the earliest (serial: the end of the installation
        before it; concurrent: the rule's earliest start, arrival aside), so it waits at
        home rather than at its site (0 = as soon as it is free).
    strategy: ``"serial"`` (the paper's: one installation at a time, in sequence order) or
        ``"concurrent"`` (beyond the paper: installations may overlap when their sites are
        ``concurrent_separation_m`` (m) apart and their struts share no node; starts stay
        in sequence order).
    uncertainty_pad_m: how far (m, k sigma) a robot may fly off its committed trajectory
        under dispersions (:mod:`truss_assembly.core.uncertainty`; 0: an exact world):
        nominal tracks are kept ``min_separation_m + 2 pad`` apart, a burn's exhaust
        ``pad`` away from the other robots, and the robot keep-outs sent to the planners
        grow by ``pad`` (the planners' margin grows by it too: one pad per body).
    clear_way_m: when every option for a transfer failed, the holding robots within this
        distance (m) of the straight line from its start to its goal are sent to their
        depots (verified transfers, like any other) and the transfer is planned once
        more; failing that, the robot itself flies out to its depot and from there to
        the goal (0 = off: the task fails).
    """

    min_separation_m: float = 2.0
    robot_radius_m: float = DEFAULT_ROBOT.radius_m
    safety_margin_m: float = DEFAULT_ROBOT.safety_margin_m
    keep_out_pad_m: float = 0.25
    clearance_tolerance_m: float = 1e-6
    arrival_tolerance_m: float = 1e-3
    replan_seeds: int = 3
    delay_step_s: float = 20.0
    max_delays: int = 6
    keep_out_horizon_s: float = 2000.0
    lead_time_s: float = 60.0
    turnaround_s: float = 1.0
    base_seed: int = 1
    plume_half_angle_rad: float = DEFAULT_ROBOT.plume_half_angle_rad
    plume_length_m: float = DEFAULT_ROBOT.plume_length_m
    time_budget_s: float = 0.0
    time_budget_max_s: float = 0.0
    max_flight_time_s: float = 0.0
    delta_v_max_mps: float = 0.0
    standby_distances_m: tuple[float, ...] = (0.5, 1.5, 3.0)
    park_after_installs: int = 0
    park_lead_s: float = 0.0
    clear_way_m: float = 0.0
    uncertainty_pad_m: float = 0.0
    strategy: str = "serial"
    concurrent_separation_m: float = 4.0

    def __post_init__(self):
        for name in ("min_separation_m", "robot_radius_m", "safety_margin_m",
                     "keep_out_pad_m", "clearance_tolerance_m",
                     "arrival_tolerance_m", "delay_step_s", "keep_out_horizon_s",
                     "lead_time_s", "turnaround_s", "time_budget_s", "time_budget_max_s",
                     "max_flight_time_s", "delta_v_max_mps", "plume_length_m",
                     "park_lead_s", "clear_way_m", "uncertainty_pad_m",
                     "concurrent_separation_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"CoordinationOptions.{name} must be finite and >= 0, "
                                 f"got {v!r}")
        if not 0 < self.plume_half_angle_rad <= math.pi / 2:
            raise ValueError("CoordinationOptions.plume_half_angle_rad must be in (0, pi/2], "
                             f"got {self.plume_half_angle_rad!r}")
        if self.strategy not in STRATEGIES:
            raise ValueError(f"CoordinationOptions.strategy must be one of {STRATEGIES}, got "
                             f"{self.strategy!r}")
        if self.replan_seeds < 1 or self.max_delays < 0:
            raise ValueError("CoordinationOptions: replan_seeds >= 1 and max_delays >= 0")
        if self.min_separation_m < 2.0 * self.robot_radius_m:
            raise ValueError(f"CoordinationOptions.min_separation_m "
                             f"({self.min_separation_m} m) must be at least twice "
                             f"robot_radius_m ({self.robot_radius_m} m): bodies would touch")
        d = tuple(float(x) for x in self.standby_distances_m)
        if not all(math.isfinite(x) and x >= 0 for x in d):
            raise ValueError("CoordinationOptions.standby_distances_m must be finite >= 0")
        object.__setattr__(self, "standby_distances_m", d)


#: CoordinationOptions field -> (cell-config parameter, description). The coordinator node
#: declares exactly these, with the dataclass's defaults (``coordination.*`` in its section,
#: the robots' body and exhaust cone from ``/**``: one source with the planners); in-process
#: runs read a config the same way (:func:`truss_assembly.core.cell_config.coordination_options`).
COORDINATION_PARAMETERS: dict[str, tuple[str, str]] = {
    "min_separation_m": ("coordination.min_separation_m",
                         "m, smallest allowed robot-centre distance"),
    "robot_radius_m": ("robots.radius_m", "m, robot body radius"),
    "safety_margin_m": ("robots.safety_margin_m", "m, the planners' extra keep-out margin"),
    "keep_out_pad_m": ("coordination.keep_out_pad_m",
                       "m, added to the separation in robot keep-outs"),
    "replan_seeds": ("coordination.replan_seeds", "planner attempts per departure"),
    "delay_step_s": ("coordination.delay_step_s", "s, departure delay step"),
    "max_delays": ("coordination.max_delays", "departure delays tried"),
    "keep_out_horizon_s": ("coordination.keep_out_horizon_s",
                           "s, other robots' tracks sent to the planner"),
    "lead_time_s": ("coordination.lead_time_s", "s sim time between now and a departure"),
    "turnaround_s": ("coordination.turnaround_s",
                     "s between an installation end and the next departure"),
    "base_seed": ("coordination.base_seed", "seed of the first plan request"),
    # robot-robot plumes across commits (eq. 14): the planners' cone (one source)
    "plume_half_angle_rad": ("robots.plume_half_angle_rad", "rad, exhaust cone half-angle"),
    "plume_length_m": ("robots.plume_length_m", "m, exhaust cone length (0 = no plume check)"),
    "time_budget_s": ("coordination.plan_time_budget_s",
                      "s wall time per plan (0 = planner's value)"),
    "time_budget_max_s": ("coordination.plan_time_budget_max_s",
                          "s, budget doubled up to this after a plan ran out of time"),
    "max_flight_time_s": ("coordination.max_flight_time_s",
                          "s, T_max per transfer (0 = planner's value)"),
    "park_after_installs": ("coordination.park_after_installs",
                            "back to the depot when the next installation is this many "
                            "tasks away (0 = never)"),
    "park_lead_s": ("coordination.park_lead_s",
                    "s, leave the depot no earlier than this before the installation can "
                    "start (0 = when free)"),
    "strategy": ("coordination.strategy",
                 "serial (one installation at a time, the paper's) or concurrent"),
    "concurrent_separation_m": ("coordination.concurrent_separation_m",
                                "m, installations overlap only this far apart (concurrent)"),
    "clear_way_m": ("coordination.clear_way_m",
                    "m, after a failed transfer, robots holding this close to its way go "
                    "home and it is planned again (0 = off)"),
}
