"""Command line: ``srwbc-viz serve | run | bench``."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from srwbc_viz.errors import SrwbcError

__all__ = ["main"]


def _bench(args: argparse.Namespace) -> int:
    from srwbc_viz import bench

    result = bench.bench_controller(steps=args.steps)
    if args.scaling_steps > 0:
        result["controller_scaling_us"] = bench.bench_scaling(steps=args.scaling_steps)
    if args.loop_seconds > 0:
        result["loop_realtime"] = bench.bench_loop(seconds=args.loop_seconds)
    if args.headless_seconds > 0:
        steal = bench.StealMeter()
        result["headless_speedup"] = bench.bench_headless(sim_seconds=args.headless_seconds)
        result["headless_cpu_steal_percent"] = steal.percent()
    print(json.dumps(result, indent=None if args.json else 2) if args.json else bench.format_table(result))
    return 0


def _serve(args: argparse.Namespace) -> int:
    import signal

    from srwbc_viz.viz.app import App

    app = App(host=args.host, port=args.port, scenario=args.scenario, sensing=args.sensing)
    signal.signal(signal.SIGTERM, lambda *_: app.request_stop())  # stop cleanly (the loop process too)
    print(f"srwbc-viz: serving on {app.url}  (loop priority: {app.sim.priority}; Ctrl-C to stop)", flush=True)
    try:
        app.run()
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0


def _run(args: argparse.Namespace) -> int:
    from srwbc_viz.sim.headless import run_scenario
    from srwbc_viz.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario, transition=args.transition)
    if args.duration is not None and not args.duration > 0:
        raise SrwbcError(f"--duration must be > 0 s, got {args.duration}")
    _log, metrics = run_scenario(scenario, args.out, duration=args.duration, sensing=args.sensing,
                                 progress=not args.quiet)
    print(json.dumps(metrics, indent=2))
    print(f"wrote {args.out}/log.npz, {args.out}/metrics.json", file=sys.stderr)
    return 1 if metrics["diverged"] else 0


def _compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from srwbc_viz import analysis
    from srwbc_viz.sim.headless import run_many
    from srwbc_viz.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)  # validate before starting workers
    out = Path(args.out)
    modes = ("smooth", "hard", "dls")
    jobs = [{"scenario": str(scenario.source), "transition": m, "out": str(out / m), "duration": args.duration}
            for m in modes]
    results = run_many(jobs, workers=args.workers)
    logs = {m: analysis.load_log(out / m / "log.npz") for m in modes}
    mask = analysis.singular_mask(logs["smooth"])  # one set of singular intervals for every mode
    per_mode = {m: analysis.sim1_metrics(logs[m], mask) for m in modes}
    comparison = {"scenario": scenario.name, **analysis.comparison_metrics(per_mode),
                  "diverged": {m: r["metrics"]["diverged"] for m, r in zip(modes, results, strict=True)}}
    analysis.figure_comparison(logs, out / "comparison.png")
    analysis.write_json(out / "comparison.json", comparison)
    print(json.dumps(comparison, indent=2))
    print(f"wrote {out}/comparison.png, {out}/comparison.json and one run per mode in {out}/<mode>/", file=sys.stderr)
    return 0


def _range(text: str) -> list[float]:
    try:
        lo, hi, count = text.split(":")
        values = np.linspace(float(lo), float(hi), int(count))
    except ValueError:
        raise SrwbcError(f"--h-ratio must be START:STOP:COUNT (e.g. 0.1:0.9:9), got {text!r}") from None
    if not (np.all(values > 0) and np.all(values < 1)) or len(values) < 1:
        raise SrwbcError(f"--h-ratio values must lie in (0, 1), got {text!r}")
    return [round(float(v), 6) for v in values]


def _sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from srwbc_viz import analysis
    from srwbc_viz.sim.headless import run_many
    from srwbc_viz.sim.scenario import load_scenario

    ratios = _range(args.h_ratio)
    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    jobs = [{"scenario": str(scenario.source), "controller": {"activation_width_ratio": r},
             "out": str(out / f"h{r:.3f}"), "duration": args.duration} for r in ratios]
    results = run_many(jobs, workers=args.workers)
    rows = []
    for r, result in zip(ratios, results, strict=True):
        log = analysis.load_log(Path(result["out"]) / "log.npz")
        m = analysis.sim1_metrics(log)
        rows.append({"h_ratio": r, "max_tau_rate": m["max_tau_rate"], "p99_tau_rate": m["p99_tau_rate"],
                     "rms_tcp_error_mm": round(1000 * analysis.rms_tcp_error(log), 3),
                     "diverged": result["metrics"]["diverged"]})
    analysis.figure_sweep(rows, out / "sweep.png")
    analysis.write_json(out / "sweep.json", {"scenario": scenario.name, "rows": rows})
    print(json.dumps(rows, indent=2))
    print(f"wrote {out}/sweep.png, {out}/sweep.json", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="srwbc-viz", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("serve", help="the interactive simulation in the browser (what app.py runs)")
    s.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080); a busy port is an error")
    s.add_argument("--scenario", default="free", help="scenario to start with (default free)")
    s.add_argument("--sensing", choices=("ideal", "observer"), default="ideal", help="external force sensing")
    s.set_defaults(func=_serve)
    r = sub.add_parser("run", help="run a scenario headless, as fast as possible; write log and metrics")
    r.add_argument("scenario", help="scenario name in static_config/scenarios (e.g. free, sim1, sim2) or a .toml path")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    r.add_argument("--transition", choices=("smooth", "hard", "dls"), default=None,
                   help="transition mode (default: the scenario's controller setting)")
    r.add_argument("--sensing", choices=("ideal", "observer"), default="ideal",
                   help="external forces for the controller: ideal, or τ_ext from a momentum observer")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_run)
    c = sub.add_parser("compare", help="run a scenario with smooth, hard and dls transitions and overlay them")
    c.add_argument("scenario", help="scenario name or path (e.g. sim1)")
    c.add_argument("--out", required=True, help="output directory")
    c.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    c.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    c.set_defaults(func=_compare)
    w = sub.add_parser("sweep", help="sweep the activation width h/δ of a scenario (parallel runs)")
    w.add_argument("scenario", help="scenario name or path (e.g. sim1)")
    w.add_argument("--h-ratio", default="0.1:0.9:9", help="START:STOP:COUNT of h/δ (default 0.1:0.9:9)")
    w.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    w.add_argument("--out", required=True, help="output directory")
    w.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    w.set_defaults(func=_sweep)
    b = sub.add_parser("bench", help="controller timings (median and p99)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--steps", type=int, default=3000, help="controller steps to time (default 3000)")
    b.add_argument("--scaling-steps", type=int, default=2000,
                   help="steps per robot of controller_scaling_us (example-robot-data; default 2000; 0: skip)")
    b.add_argument("--loop-seconds", type=float, default=60.0,
                   help="seconds of the realtime loop with a telemetry consumer (default 60; 0: skip)")
    b.add_argument("--headless-seconds", type=float, default=5.0,
                   help="simulated seconds of the headless speed run (default 5; 0: skip)")
    b.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SrwbcError as exc:
        print(f"srwbc-viz: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
