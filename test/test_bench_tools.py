"""bench/paired_options.py: option parsing and the paired run's report (same plans
detected bit for bit; a setting that changes the tree reported as other plans)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("paired_options",
                                                  ROOT / "bench" / "paired_options.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_changes_are_parsed_by_type():
    po = _load()
    assert po.parse_changes(["milestone_growth=4", "k_weight=0.003", "refine=false"]) == {
        "milestone_growth": 4, "k_weight": 0.003, "refine": False}
    for bad in (["milestone_growth"], ["=3"], ["k_weight=fast"]):
        with pytest.raises(SystemExit):
            po.parse_changes(bad)


@pytest.mark.parametrize("change, same", [("time_budget_s=500", "yes"),
                                          ("milestone_growth=4", "no")])
def test_paired_run_reports_whether_the_plans_are_the_same(capsys, change, same):
    po = _load()
    assert po.main(["--set", change, "--dt", "2.0", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    assert "paired B/A: median" in out
    assert out.strip().endswith(same)


def test_unknown_or_invalid_options_are_refused():
    po = _load()
    for change in ("bogus=1", "milestone_growth=0"):
        with pytest.raises(SystemExit, match="--set"):
            po.main(["--set", change, "--rounds", "1"])
