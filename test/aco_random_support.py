"""Shared pieces of the ACO-on-random-trusses test (test/test_aco_random_trusses.py) and
bench (bench/aco_random_trusses.py): the seeded truss set, the cell's robots and time
model, and the stored exact optima.

Positions in m (structure frame = LVLH: x radial, y along-track, z orbit normal); times
in s from sequence start.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from truss_assembly.core.lattice import random_octet_truss
from truss_assembly.core.truss import Truss, load_truss

REPO = Path(__file__).resolve().parents[1]
#: exact optima of :func:`random_octet_set` and the paper case (bench --write-optima)
OPTIMA_PATH = REPO / "test" / "data" / "aco_random_optima.json"
#: how many random trusses, and their SVE counts ``5 + k % 6``
SET_SIZE = 20


def random_octet_set() -> list[tuple[int, Truss]]:
    """(k, truss) for k = 0..19: :func:`~truss_assembly.core.lattice.random_octet_truss`
    with ``np.random.default_rng(k)`` and ``5 + k % 6`` SVEs (4 trusses each of 5 and 6
    SVEs, 3 each of 7-10), 2 m struts, sites 1.5 m off the struts (the paper case's)."""
    return [(k, random_octet_truss(np.random.default_rng(k), 5 + k % 6, name=f"random_{k}"))
            for k in range(SET_SIZE)]


def cell_setting():
    """(SequencerOptions, RobotFleet) of config/cell.yaml: its 3 robots at their depots,
    its time model and ACO settings."""
    from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options
    from truss_assembly.core.config import load_cell_config
    cfg = load_cell_config(REPO / "config" / "cell.yaml")
    return sequencer_options(cfg), fleet_of_cell(cfg)


def paper_case() -> Truss:
    return load_truss(REPO / "config" / "trusses" / "paper_case.yaml")


def stored_optima() -> dict:
    """{truss k (int) or "paper_case": its record} of :data:`OPTIMA_PATH` (``n_sves``,
    ``n_struts``, ``greedy_s``, ``exact_s``, ``optimal_orders``)."""
    records = json.loads(OPTIMA_PATH.read_text())["trusses"]
    return {r["truss"]: r for r in records}
