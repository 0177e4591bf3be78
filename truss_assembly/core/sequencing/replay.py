"""Replays of a plan: its value by the vectorized time model, the same plan on access-aware
install sites, and the scalar replay that builds the :class:`~.result.Task` list.

Positions in m in the truss's structure frame (= LVLH: x radial, y along-track, z orbit
normal, unless the cell places the truss elsewhere); times in s from sequence start. See
docs/sequencing.md.
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.access import AccessOptions, access_sites
from truss_assembly.core.sequencing.batch import Batch
from truss_assembly.core.sequencing.model import Problem
from truss_assembly.core.sequencing.result import SequenceResult
from truss_assembly.core.tasks import Task


def plan_value(prob: Problem, plan) -> float:
    """Assembly time (s) of a plan with its lower-level choices kept as they are (the
    vectorized time model, one lane)."""
    batch = Batch.start(prob, 1)
    for sve, option in zip(*plan):
        if option < 0 or batch.assembled[0, sve]:
            continue
        options = np.array([option], np.int64)
        results = prob.evaluate(batch.robot_site, batch.robot_free_s, batch.end_s,
                                batch.last_dir, batch.last_crew_bits, batch.first, options)
        batch.apply(prob, [0], [sve], options, results)
    return float(batch.end_s[0])


def with_access_sites(prob: Problem, plan, options: AccessOptions):
    """The plan (same SVE order, directions, start struts and crews, so the same strut
    order) on a problem whose struts sit at the access-aware sites of that order
    (:func:`truss_assembly.core.access.access_sites`; already-installed struts keep
    theirs). Returns (problem, plan, assembly time s). The search's transfer estimates
    used the static sites; this replay is what the tasks carry, so the sequence's times,
    the coordinator's goals and the simulator's site check use the same points."""
    strut_order, robots = [], []
    for option in plan[1]:
        if option >= 0:
            struts, crew = prob.tasks_of(option)
            strut_order.extend(struts.tolist())
            robots.extend(crew.tolist())
    done = np.flatnonzero(prob.installed_at_start[:prob.n_struts])
    access = access_sites(prob.truss, strut_order, options, installed=done, robots=robots)
    truss = prob.truss.with_sites(access.sites)
    assembled = [int(prob.truss.strut_ids[i]) for i in done]
    moved = Problem(truss, prob.fleet, prob.options, prob.cost, assembled)
    moved_plan = moved.resolve(prob.portable(plan))
    return moved, moved_plan, plan_value(moved, moved_plan)


def _conflict_end(prob: Problem, site_of, free_at, struts) -> float:
    """s, concurrent strategy: the latest end of the robots' last installs (at sites
    ``site_of``, ending at ``free_at``) that conflict with any of ``struts``; -inf if none
    (the scalar twin of :meth:`~.model.Problem.conflict_free_s`)."""
    ends = [free_at[r] for r in range(prob.n_robots)
            if prob.conflicts[site_of[r], struts].any()]
    return max(ends, default=-math.inf)


def build_result(prob: Problem, plan, solver, seed, runtime_s, info) -> SequenceResult:
    """Replay a plan with the scalar time model (independent of the max-plus one): robot r
    transfers from its last site as soon as it is free; an install starts at
    ``max(arrival, end of the previous install + gap)``, the gap being ``crew_change_s``
    (crew set changed) + ``direction_change_s`` (direction changed) before an SVE's first
    install, none before the very first. Concurrent strategy: at ``max(arrival, start of
    the previous install, end of every install of its SVE it conflicts with)``, an SVE's
    first install at ``max(start of the previous install, end of every robot's last
    install that conflicts with any of the SVE's struts) + gap``."""
    order, choices = plan
    truss, time_model, pool = prob.truss, prob.time_model, prob.pool
    robot_site, robot_free_s = prob.initial_robots()
    site_of, free_at = robot_site.tolist(), robot_free_s.tolist()
    end_s, last_dir, last_crew = 0.0, 0, None
    first = not prob.installed_at_start[:prob.n_struts].any()
    # task indices count the mission's execution order: a sequence planned with assembled
    # struts starts after them (indices then never repeat across a replan)
    first_index = int(prob.installed_at_start[:prob.n_struts].sum())
    tasks, directions = [], {}
    xyz = prob.sites.xyz
    for sve, option in zip(order, choices):
        sve_id = truss.sve_ids[sve]
        if option < 0:
            directions[sve_id] = 0
            continue
        struts, robots = prob.tasks_of(option)
        crew = set(robots.tolist())
        direction = int(pool.direction[option])
        directions[sve_id] = direction
        gap = 0.0
        if not first:
            gap += time_model.crew_change_s if crew != last_crew else 0.0
            gap += time_model.direction_change_s if direction != last_dir else 0.0
        if prob.concurrent:
            earliest = end_s if first else max(
                end_s - prob.overlap_s, _conflict_end(prob, site_of, free_at, struts)) + gap
        else:
            earliest = end_s + gap
        sve_ends: list[tuple[int, float]] = []        # (strut, end) of this SVE's installs
        for strut, robot in zip(struts.tolist(), robots.tolist()):
            transfer = float(prob.cost(np.array([robot]), np.array([site_of[robot]]),
                                       np.array([strut]), prob.sites)[0])
            start = max(free_at[robot] + transfer, earliest)
            if prob.concurrent:       # after the SVE's installs it conflicts with
                start = max([start] + [e for p, e in sve_ends if prob.conflicts[p, strut]])
            tasks.append(Task(
                first_index + len(tasks), int(truss.strut_ids[strut]), prob.fleet.ids[robot],
                xyz[strut], time_model.install_time_s, sve_id=sve_id, direction=direction,
                planned_start_s=start, planned_transfer_start_s=free_at[robot],
                planned_transfer_s=transfer))
            free_at[robot] = start + time_model.install_time_s
            site_of[robot] = strut
            sve_ends.append((strut, free_at[robot]))
            # serial: the next install waits for this one's end; concurrent: its start
            earliest = start if prob.concurrent else free_at[robot]
        end_s = free_at[robot] if prob.concurrent else earliest
        last_dir, last_crew, first = direction, crew, False
    return SequenceResult(
        solver=solver, seed=seed, sve_order=tuple(truss.sve_ids[j] for j in order),
        directions=directions, tasks=tuple(tasks), assembly_time_s=float(end_s),
        iterations=int(info["iterations"]), best_iteration=int(info["best_iteration"]),
        evaluations=int(info["evaluations"]), runtime_s=float(runtime_s),
        optimal_orders=tuple(tuple(truss.sve_ids[j] for j in o)
                             for o in info.get("optimal_orders", ())),
        history=tuple(info.get("history", ())),
        ants_best_s=float(info.get("ants_best", math.nan)),
        access_dead_sites=int(info.get("access_dead_sites", -1)))
