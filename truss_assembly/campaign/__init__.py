"""Campaigns: seeded in-process missions over a parameter grid (``truss-cell campaign``).

* :mod:`~truss_assembly.campaign.parameters` -- the grid's dotted names: where each goes
  (a cell-config parameter or a :class:`~truss_assembly.core.montecarlo.MonteCarloOptions`
  field) and how the value a run actually used is read back from its objects;
* :mod:`~truss_assembly.campaign.spec` -- ``SPEC.yaml`` (config, seeds, grid, mode) and
  its cases (seeds x grid points, each with a stable id);
* :mod:`~truss_assembly.campaign.cases` -- one case, run in-process: a results row;
* :mod:`~truss_assembly.campaign.results` -- ``results.csv``, written row by row;
* :mod:`~truss_assembly.campaign.summary` -- ``summary.md`` and its plots;
* :mod:`~truss_assembly.campaign.runner` -- the Dask driver (the only module importing
  Dask).

docs/campaign.md describes the spec and the outputs.
"""
