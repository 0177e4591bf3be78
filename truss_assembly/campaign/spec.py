"""A campaign's ``SPEC.yaml`` and its cases (seeds x grid points).

Layout (docs/campaign.md has the details)::

    config: ../cell.yaml            # a cell config, relative to this file
                                    # (default: config/cell.yaml of the package)
    mode: cell                      # cell (the config's truss and cell) or scenario
                                    # (the Monte Carlo's random missions)
    seeds: {first: 1, count: 10}    # seeds first .. first + count - 1
    grid:                           # a cartesian product ({} or absent: the config as is)
      robots.plume_length_m: [4.0, 8.0]
      orbit.eccentricity: [0.0, 0.1]

Every case is one seed at one grid point. Its id is the first 16 hex digits of the
SHA-256 of ``{mode, the config file's SHA-256, the grid point (name -> value, sorted),
seed}`` as JSON: the same spec and config give the same ids on any machine and in any
run, so results can be matched across runs and a run can resume.

Everything is checked when the spec is read, before any mission runs: the fields, every
grid name (:func:`~truss_assembly.campaign.parameters.reader`), and every grid point's
options are built (the cell setup, or the Monte Carlo and planner options) and read back
(a value the run would not use is an error). Errors are one-line
:class:`~truss_assembly.core.errors.UserError` naming the spec file and the field.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from truss_assembly.campaign.parameters import (
    MODES,
    NOT_COMPARED,
    RunObjects,
    monte_carlo_options,
    read_back,
    reader,
    same_value,
    split_point,
    to_text,
    with_overrides,
)
from truss_assembly.core.config import default_config_path, load_cell_config, load_yaml
from truss_assembly.core.errors import UserError

KEYS = ("config", "mode", "seeds", "grid")


@dataclass(frozen=True)
class CampaignCase:
    """One mission of a campaign: ``seed`` at grid ``point`` ((name, value), ... in the
    spec's order) of ``mode``, with the cell config at ``config_path``; ``case_id`` is
    stable (module doc), ``point_label`` names the point (``name=value, ...``)."""

    case_id: str
    mode: str
    seed: int
    point: tuple
    point_label: str
    config_path: str


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec (module doc). ``grid``: ((name, (values...)), ...) in the
    spec's order; ``config_sha``: SHA-256 of the config file (part of every case id)."""

    source: str
    config_path: Path
    mode: str
    first_seed: int
    seed_count: int
    grid: tuple
    config_sha: str

    @property
    def grid_names(self) -> list[str]:
        return [name for name, _values in self.grid]

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.seed_count)

    def points(self) -> list[tuple]:
        """The grid points, ((name, value), ...) each, in cartesian-product order."""
        names = self.grid_names
        return [tuple(zip(names, combo))
                for combo in itertools.product(*(values for _n, values in self.grid))]

    def cases(self) -> list[CampaignCase]:
        """Every case: for each seed, every grid point (so early results cover all)."""
        return [CampaignCase(case_id(self.mode, self.config_sha, point, seed), self.mode,
                             seed, point, point_label(point), str(self.config_path))
                for seed in self.seeds for point in self.points()]


def point_label(point: tuple) -> str:
    """``name=value, ...`` of a grid point; ``config as is`` for the empty grid."""
    return ", ".join(f"{name}={to_text(value)}" for name, value in point) or "config as is"


def case_id(mode: str, config_sha: str, point: tuple, seed: int) -> str:
    """The stable id of a case (module doc)."""
    text = json.dumps({"mode": mode, "config": config_sha,
                       "point": sorted([name, value] for name, value in point),
                       "seed": int(seed)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate ``SPEC.yaml`` (module doc)."""
    path = Path(path)
    return spec_from_mapping(load_yaml(path), str(path), path.resolve().parent)


def spec_from_mapping(data: Any, source: str, base_dir: Path) -> CampaignSpec:
    """Validate a spec mapping (``config`` relative to ``base_dir``); UserError naming
    ``source`` and the field."""
    if not isinstance(data, dict):
        raise UserError(source, "file", "expected a mapping with config, mode, seeds, grid")
    unknown = [str(k) for k in data if k not in KEYS]
    if unknown:
        raise UserError(source, unknown[0], f"unknown field (known: {', '.join(KEYS)})")
    mode = data.get("mode")
    if mode is None:
        raise UserError(source, "mode", "missing (scenario or cell)")
    if mode not in MODES:
        raise UserError(source, "mode", f"{mode!r}: expected scenario or cell")
    config = data.get("config")
    if config is None:
        config_path = default_config_path()
    elif isinstance(config, str) and config:
        config_path = Path(config) if Path(config).is_absolute() else base_dir / config
    else:
        raise UserError(source, "config", f"expected a file path, got {config!r}")
    first, count = _seeds(source, data.get("seeds"))
    grid = _grid(source, mode, data.get("grid"))
    cfg = load_cell_config(config_path)
    spec = CampaignSpec(source, config_path.resolve(), mode, first, count, grid,
                        hashlib.sha256(config_path.read_bytes()).hexdigest())
    for point in spec.points():
        check_point(spec, cfg, point)
    return spec


def _seeds(source: str, seeds: Any) -> tuple[int, int]:
    if not isinstance(seeds, dict):
        raise UserError(source, "seeds", "expected {first: N, count: M}")
    unknown = [str(k) for k in seeds if k not in ("first", "count")]
    if unknown:
        raise UserError(source, f"seeds.{unknown[0]}", "unknown field (first, count)")
    values = []
    for key, least in (("first", 0), ("count", 1)):
        v = seeds.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise UserError(source, f"seeds.{key}", f"expected an integer >= {least}, got {v!r}")
        values.append(v)
    return values[0], values[1]


def _scalar_or_list(v: Any) -> bool:
    if isinstance(v, (bool, int, float, str)):
        return True
    return isinstance(v, list) and all(isinstance(x, (bool, int, float, str)) for x in v)


def _grid(source: str, mode: str, grid: Any) -> tuple:
    if grid is None:
        return ()
    if not isinstance(grid, dict):
        raise UserError(source, "grid", "expected a mapping of parameter names to lists")
    out = []
    for name, values in grid.items():
        field = f"grid.{name}"
        if not isinstance(name, str) or not name:
            raise UserError(source, f"grid.{name!r}", "expected a parameter name")
        try:
            reader(mode, name)
        except ValueError as exc:
            raise UserError(source, field, str(exc)) from None
        if not isinstance(values, list) or not values:
            raise UserError(source, field, f"expected a non-empty list of values, got "
                            f"{values!r}")
        for v in values:
            if not _scalar_or_list(v):
                raise UserError(source, field, f"value {v!r}: expected a number, string, "
                                "boolean or a list of them")
        texts = [json.dumps(v) for v in values]
        if len(set(texts)) != len(texts):
            raise UserError(source, field, "a value is listed twice")
        out.append((name, tuple(values)))
    return tuple(out)


def run_objects(spec: CampaignSpec, cfg, point: tuple, seed: int) -> RunObjects:
    """The objects a case at ``point`` would run with, built without running (the cell
    setup, or the Monte Carlo and planner options on a stand-in orbit)."""
    from truss_assembly.core import cell_config
    from truss_assembly.core.cell_run import prepare_cell
    from truss_assembly.core.dynamics import Orbit
    from truss_assembly.core.montecarlo import coordination_options, planner_options

    fields, params = split_point(dict(point))
    cfg = with_overrides(cfg, params)
    if spec.mode == "cell":
        setup = prepare_cell(cfg, seed)
        return RunObjects(planner=setup.planner_options, orbit=setup.orbit,
                          coordination=setup.coordination_options, cell=setup)
    options = monte_carlo_options(fields)
    popts = planner_options(options, Orbit(7.2e6, 0.0), cell_config.planner_options(cfg))
    return RunObjects(planner=popts, coordination=coordination_options(options, popts, seed),
                      monte_carlo=options)


def check_point(spec: CampaignSpec, cfg, point: tuple) -> None:
    """Build a grid point's objects and read every grid name back (module doc)."""
    names = dict(point)
    try:
        objs = run_objects(spec, cfg, point, spec.first_seed)
    except UserError as exc:
        if exc.field in names:              # a config error caused by the grid's value
            raise UserError(spec.source, f"grid.{exc.field}",
                            f"value {names[exc.field]!r}: {exc.problem}") from None
        if not point:
            raise
        # caused by the point some other way (a robot count without depots, a truss file)
        raise UserError(spec.source, f"grid.{point[0][0]}" if len(point) == 1 else "grid",
                        f"{point_label(point)}: {exc}") from None
    except ValueError as exc:               # MonteCarloOptions / PlannerOptions refusals
        m = re.match(r"(?:MonteCarloOptions|PlannerOptions|CoordinationOptions)\.(\w+)",
                     str(exc))
        field = next((n for n in names if m and n.split(".")[-1] == m.group(1)), None)
        raise UserError(spec.source, f"grid.{field}" if field else "grid",
                        f"{point_label(point)}: {exc}") from None
    for name, asked in point:
        try:
            ran = read_back(spec.mode, name, objs)
        except ValueError as exc:
            raise UserError(spec.source, f"grid.{name}", str(exc)) from None
        if name not in NOT_COMPARED and not same_value(asked, ran):
            raise UserError(spec.source, f"grid.{name}", f"value {asked!r}: the run would "
                            f"use {ran!r}")
