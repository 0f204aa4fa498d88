"""Read a run's ``log.npz`` and plot one level's activations (17) over time, one line per singular direction.

A run (``srwbc-viz run sim1 --out runs/sim1``, ``srwbc-viz export REC.npz --out DIR``, a sweep's run) writes
``log.npz``: one row per control step; ``t`` [s]; ``task_names``; per level i = 1..r the arrays ``act_i``
(T, dim_i: the activation aᵢ,ₖ of each direction, 1 = fully active, 0 = off, sorted by σ descending),
``sigma_i``, ``err_i``, ``delta_i`` (the threshold δᵢ) and more (``srwbc_viz.sim.quantities`` declares them).

Run it::

    python examples/plot_activations.py runs/sim1/log.npz --level right_tcp_position --out act.png
    python examples/plot_activations.py --quick --out act.png   # runs 7 s of sim1 headless first (CI)

Without a log it runs sim1 headless into the folder of ``--out`` (its full 13 s; ``--quick``: 7 s, into its
first singular interval, which starts at 6.2 s). It saves the figure (matplotlib, Agg: no display needed) and
prints, per direction, the time spent below full activation and the smallest activation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from srwbc_viz.analysis import load_log


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", nargs="?", type=Path, help="a run's log.npz (default: run sim1 first)")
    parser.add_argument("--level", default="right_tcp_position", help="the level's task name")
    parser.add_argument("--out", type=Path, default=Path("activations.png"), help="the figure (PNG)")
    parser.add_argument(
        "--quick", action="store_true", help="without a log: run 7 s of sim1, the first singular interval (for CI)"
    )
    args = parser.parse_args(argv)

    log_path = args.log
    if log_path is None:
        from srwbc_viz.scenario import load_scenario
        from srwbc_viz.sim.headless import run_scenario

        run_dir = args.out.parent / "sim1_run"
        run_scenario(
            load_scenario("sim1"), run_dir, duration=7.0 if args.quick else None, progress=False, figures=False
        )
        log_path = run_dir / "log.npz"
    log = load_log(log_path)
    names = [str(n) for n in log["task_names"]]
    if args.level not in names:
        raise SystemExit(f"no level {args.level!r} in {log_path}; its levels: {', '.join(names)}")
    i = names.index(args.level) + 1  # log.npz numbers levels from 1
    t, act = log["t"], log[f"act_{i}"]  # act: (T, dim): one column per singular direction

    fig, ax = plt.subplots(figsize=(7, 3))
    for k in range(act.shape[1]):
        ax.plot(t, act[:, k], label=f"direction {k + 1}")
    ax.set(xlabel="t [s]", ylabel="activation", ylim=(-0.05, 1.05), title=f"level {i}: {args.level}")
    ax.legend(loc="lower left")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    plt.close(fig)

    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    result = {
        "log": str(log_path),
        "level": args.level,
        "figure": str(args.out),
        "steps": len(t),
        "min_activation": [round(float(a), 6) for a in act.min(axis=0)],
        "seconds_below_full": [round(float(np.sum(a < 1.0) * dt), 3) for a in act.T],
    }
    return result


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
