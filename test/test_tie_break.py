"""The sequencer's tie-break (aco.tie_break): of the plans tying the best value, the one
the execution model predicts to finish first. Paper case = config/cell.yaml."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from truss_assembly.core.cell_config import sequencer_options
from truss_assembly.core.cell_run import prepare_cell
from truss_assembly.core.config import load_cell_config
from truss_assembly.core.errors import UserError
from truss_assembly.core.sequencing import Sequencer
from truss_assembly.core.sequencing.execution import ExecutionModel
from truss_assembly.core.sequencing.options import AcoOptions

CELL = Path(__file__).resolve().parents[1] / "config" / "cell.yaml"
PAPER_OPTIMUM_S = 1754.68


@pytest.fixture(scope="module")
def paper():
    setup = prepare_cell(load_cell_config(CELL))
    model = ExecutionModel.of_cell(setup.planner_options, setup.coordination_options)
    starts = dict(zip(setup.fleet.ids, setup.fleet.start_xyz))
    return setup, model.makespan_key(starts, setup.origin_m)


def _solve(setup, key, tie_break: str, solver: str = "aco", seed: int = 1):
    options = setup.sequencer_options
    options = dataclasses.replace(options, aco=dataclasses.replace(options.aco,
                                                                   tie_break=tie_break))
    return Sequencer(options).solve(setup.truss, setup.fleet, solver=solver, seed=seed,
                                    rng=np.random.default_rng(seed), tie_break=key)


def test_aco_returns_the_tied_plan_the_execution_model_predicts_fastest(paper):
    setup, key = paper
    chosen = _solve(setup, key, "execution")
    own = _solve(setup, key, "none")
    # same objective, the seed-1 colony's own optimal order needs 7 make-room moves
    assert chosen.assembly_time_s == pytest.approx(PAPER_OPTIMUM_S, abs=0.01)
    assert own.assembly_time_s == pytest.approx(chosen.assembly_time_s, rel=1e-9)
    assert "".join(own.sve_order) == "cbgedfa" and own.tie_break_candidates == 0
    assert chosen.tie_break_candidates >= 2
    assert chosen.tie_break_keys[0] == pytest.approx(key(own))    # the solver's own first
    assert key(chosen) == pytest.approx(min(chosen.tie_break_keys))
    assert key(chosen) < key(own) - 100.0
    assert "".join(chosen.sve_order) == "cagedfb"


def test_without_a_key_the_solver_keeps_its_choice(paper):
    setup, _ = paper
    result = _solve(setup, None, "execution")
    assert "".join(result.sve_order) == "cbgedfa" and result.tie_break_candidates == 0


def test_exact_solver_ties_are_broken_too(paper):
    setup, key = paper
    exact = _solve(setup, key, "execution", solver="exact")
    assert len(exact.optimal_orders) >= 2
    assert exact.assembly_time_s == pytest.approx(PAPER_OPTIMUM_S, abs=0.01)
    assert key(exact) == pytest.approx(min(exact.tie_break_keys))
    assert exact.tie_break_candidates == min(len(exact.optimal_orders), 17)


def test_tie_break_option_is_validated(tmp_path):
    with pytest.raises(ValueError, match="tie_break"):
        AcoOptions(tie_break="fastest")
    text = CELL.read_text().replace("tie_break: execution", "tie_break: fastest")
    bad = tmp_path / "cell.yaml"
    bad.write_text(text)
    with pytest.raises(UserError, match="tie_break"):
        sequencer_options(load_cell_config(bad))
    assert sequencer_options(load_cell_config(CELL)).aco.tie_break == "execution"
