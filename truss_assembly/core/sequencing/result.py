"""What the sequencer returns: the strut installations (Table 5 entries) of a mission
sequence and how it was found.

Sites in m in the truss's structure frame (= LVLH: x radial, y along-track, z orbit normal,
unless the cell places the truss elsewhere); times in s from the start of the sequence (a
sequence planned at sim time t0 runs at t0 + planned_start_s). See docs/sequencing.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from truss_assembly.core.tasks import Task


@dataclass(frozen=True)
class SequenceResult:
    """A mission sequence and how it was found.

    sve_order: SVE ids in assembly order (complete-for-free SVEs included, no tasks).
    directions: SVE id -> direction (0 for SVEs with no tasks).
    tasks: strut installations in execution order.
    assembly_time_s: makespan by the time model (L_k); evaluations: complete sequences
    evaluated; optimal_orders: (exact solver) every optimal SVE order found;
    tie_break_candidates, tie_break_keys: plans of the same value the tie-break compared
    (the solver's own first) and their keys (s: predicted makespans), 0 / () without one;
    access_dead_sites: with ``aco.access_aware``, the sites the order leaves without
    access by the colony's own judge (:mod:`~.access_guard`, on its guard's subset of
    directions; the static sites' search), -1 when not judged.
    """

    solver: str
    seed: int | None
    sve_order: tuple[str, ...]
    directions: dict
    tasks: tuple[Task, ...]
    assembly_time_s: float
    iterations: int
    best_iteration: int
    evaluations: int
    runtime_s: float
    optimal_orders: tuple[tuple[str, ...], ...] = ()
    history: tuple[float, ...] = ()
    ants_best_s: float = math.nan
    tie_break_candidates: int = 0
    tie_break_keys: tuple[float, ...] = ()
    access_dead_sites: int = -1

    def table(self) -> str:
        """Table-5-like text: one row per SVE, ``c  (11,1), (5,2), ...`` = (strut, robot)."""
        rows = []
        by = {}
        for t in self.tasks:
            by.setdefault(t.sve_id, []).append(t)
        w = max((len(s) for s in self.sve_order), default=1)
        for s in self.sve_order:
            ts = by.get(s, [])
            d = {1: "+", -1: "-"}.get(self.directions.get(s, 0), " ")
            cells = ", ".join(f"({t.strut_id},{t.robot_id})" for t in ts) or "(complete)"
            rows.append(f"{s:<{w}}  {d}  {cells}")
        return "\n".join(rows)

    def to_json(self) -> dict:
        return {
            "solver": self.solver, "seed": self.seed, "sve_order": list(self.sve_order),
            "tasks": [{"index": t.index, "sve": t.sve_id, "strut": t.strut_id,
                       "robot": t.robot_id, "direction": t.direction, "site": list(t.site),
                       "planned_start_s": t.planned_start_s,
                       "planned_transfer_s": t.planned_transfer_s,
                       "planned_duration_s": t.install_s} for t in self.tasks],
            "assembly_time_s": self.assembly_time_s, "iterations": self.iterations,
            "best_iteration": self.best_iteration, "evaluations": self.evaluations,
            "runtime_s": self.runtime_s,
            "optimal_orders": [list(o) for o in self.optimal_orders],
            "tie_break_candidates": self.tie_break_candidates,
            "tie_break_keys": list(self.tie_break_keys),
        }
