"""A parameter study and its report: how the right hand's threshold trades tracking against torque rate in sim1.

It runs ``srwbc-viz sweep`` on a local Ray instance (the ``sweep`` extra: ``pip install -e ".[sweep]"``): sim1
with the right TCP's largest allowed reflected mass (its threshold, kg) on a grid, every run's log.npz and
metrics.json in ``OUT/runs/<run id>/``, one row per run in ``OUT/results.csv`` and ``.parquet``. Then
``srwbc-viz sweep-report`` draws each metric against the swept setting (``OUT/report/vs_<key>.png``) and the
trade-off max ‖dτ/dt‖ against the tracking error with its Pareto front (``OUT/report/tradeoff.png``). The script
reads the table back (pandas) and prints, per threshold, the largest TCP position error [mm] and ‖dτ/dt‖ [N m/s].

Run it::

    python examples/sweep_threshold.py --out runs/threshold_study            # 4 thresholds, sim1's 13 s each
    python examples/sweep_threshold.py --quick --out /tmp/threshold_study    # 2 thresholds, 0.8 s each (CI)

The same from the shell: ``srwbc-viz sweep sim1 --set task.right_tcp_position.max_reflected_inertia=10,40
--out DIR`` then ``srwbc-viz sweep-report DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from srwbc_viz.cli import main as srwbc_viz

KEY = "task.right_tcp_position.max_reflected_inertia"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/threshold_study"), help="the study's folder")
    parser.add_argument(
        "--quick", action="store_true", help="2 runs of 0.8 s (the metrics start after 0.5 s), 2 CPUs (for CI)"
    )
    args = parser.parse_args(argv)

    grids = ["--set", f"{KEY}=10,40"] if args.quick else ["--set", f"{KEY}=10:40:4"]
    if args.quick:
        grids += ["--set", "scenario.duration=0.8", "--cpus", "2", "--metrics-only"]
    code = srwbc_viz(["sweep", "sim1", *grids, "--out", str(args.out)])
    if code != 0:
        raise SystemExit(f"the sweep failed (exit code {code})")
    srwbc_viz(["sweep-report", str(args.out)])  # exit code 1 only when no run meets the (here: no) constraints

    import pandas as pd

    table = pd.read_csv(args.out / "results.csv")
    rows = {}
    for _, row in table.sort_values(KEY).iterrows():
        rows[float(row[KEY])] = {
            "status": row["status"],
            "max_tcp_position_error_mm": round(1000 * float(row["max_tcp_position_error"]), 3),
            "max_tau_rate": round(float(row["max_tau_rate"]), 3),
        }
    report = sorted(p.name for p in (args.out / "report").glob("*.png"))
    return {"runs": len(table), "by_threshold": rows, "report": report}


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
