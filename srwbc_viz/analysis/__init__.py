r"""The analysis of runs, from a run's ``log.npz`` alone, by job:

* :mod:`.metrics`: generic metrics of any hierarchy (error norms, singular intervals, each task's metrics);
* :mod:`.catalog`: the declarations of a parameter study's metrics; :mod:`.study`: their values for a run;
* :mod:`.paper`: the paper's numbers of Section V, and the report of a run (its metrics and figures);
* :mod:`.figures`: the figures;
* :mod:`.contact`: the interaction claim with real contact (force = K·depth, the rest undisturbed).

Callers use the names re-exported here (``analysis.sim1_metrics(log)``). Each module is imported when one of
its names is first used, so that reading the declarations (the CLI's help) does not load the numerics.
"""

from __future__ import annotations

import importlib

#: Each public name and the module that defines it.
_HOMES = {
    "Metric": "catalog",
    "RUN_METRICS": "catalog",
    "STUDY_METRICS": "catalog",
    "metric": "catalog",
    "tracking_metrics": "catalog",
    "contact_metrics": "contact",
    "figure_contact": "contact",
    "figure_comparison": "figures",
    "figure_fig2": "figures",
    "figure_fig3": "figures",
    "figure_fig4": "figures",
    "figure_overview": "figures",
    "TRANSIENT": "metrics",
    "error_norms": "metrics",
    "load_log": "metrics",
    "rms_tcp_error": "metrics",
    "singular_intervals": "metrics",
    "singular_mask": "metrics",
    "task_metrics": "metrics",
    "transfer_intervals": "metrics",
    "write_json": "metrics",
    "PAPER_TASKS": "paper",
    "comparison_metrics": "paper",
    "impedance_response": "paper",
    "report": "paper",
    "sim1_metrics": "paper",
    "sim2_metrics": "paper",
    "study_metrics": "study",
}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value  # the next access is a plain lookup
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOMES})
