"""Parameter studies: ``srwbc-viz sweep`` over any scenario or controller setting, on Ray.

* :mod:`~srwbc_viz.sweep.plan`: grids of settings, the runs they make, validation (no Ray).
* :mod:`~srwbc_viz.sweep.execute`: the runs as Ray tasks, resumable, and the results table.
* :mod:`~srwbc_viz.sweep.report`: ``srwbc-viz sweep-report``: figures, the Pareto front, the best settings.

Ray, pandas and pyarrow are an optional extra (``pip install -e ".[sweep]"``); the plan needs none of them.
"""

from srwbc_viz.sweep.plan import Grid, Plan, RunSpec, make_plan, parse_grid, validate

__all__ = ["Grid", "Plan", "RunSpec", "make_plan", "parse_grid", "validate"]
