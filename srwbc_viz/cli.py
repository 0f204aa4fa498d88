"""Command line: ``srwbc-viz serve | replay | export | run | compare | sweep | sweep-report | init | check | bench |
soak | verify | docs``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from srwbc_viz.control.transitions import TRANSITION_MODES, TRANSITIONS
from srwbc_viz.errors import SrwbcError

__all__ = ["main"]


def _bench(args: argparse.Namespace) -> int:
    from srwbc_viz.perf import bench

    result = bench.bench_controller(steps=args.steps)
    if args.limits_steps > 0:
        from srwbc_viz.perf.bench_limits import bench_limits

        result["controller_limits_us"] = bench_limits(
            steps=args.limits_steps, rounds=args.limits_rounds, tsid=args.tsid_python
        )
    if args.scaling_steps > 0:
        result["controller_scaling_us"] = bench.bench_scaling(steps=args.scaling_steps)
    if args.loop_seconds > 0:
        result["loop_realtime"] = bench.bench_loop(seconds=args.loop_seconds)
    if args.ghost_seconds > 0:
        result["loop_realtime_ghost"] = bench.bench_loop(seconds=args.ghost_seconds, ghost="hard")
    if args.contact_seconds > 0:  # self-collision on and the hand pressing on a table
        result["loop_realtime_contact"] = bench.bench_loop(seconds=args.contact_seconds, scenario="contact")
    if args.tiago_seconds > 0:
        result["loop_realtime_tiago_hands"] = bench.bench_loop_robot("tiago_hands", seconds=args.tiago_seconds)
    if args.headless_seconds > 0:
        steal = bench.StealMeter()
        result["headless_speedup"] = bench.bench_headless(sim_seconds=args.headless_seconds)
        result["headless_speedup_no_collision"] = bench.bench_headless(args.headless_seconds, collision=False)
        result["headless_cpu_steal_percent"] = steal.percent()
    if args.json:
        print(json.dumps(result))
    else:
        from srwbc_viz.perf.bench_limits import format_limits

        table = bench.format_table(result)
        print(
            table
            if "controller_limits_us" not in result
            else table + "\n" + "\n".join(format_limits(result["controller_limits_us"]))
        )
    return 0


def _check_before_start(scenario) -> None:
    """The checks of srwbc_viz.robot.check, in this process: a problem is one line and exit code 2 here, never a
    traceback from the loop process; warnings are printed."""
    from srwbc_viz.robot.check import run_checks
    from srwbc_viz.sim.objects import check_scenario_objects

    run_checks(scenario, sys.stderr)
    check_scenario_objects(scenario)


def _checked_scenario(name_or_path: str, **kw):
    """The scenario, loaded and checked (see _check_before_start)."""
    from srwbc_viz.scenario import load_scenario

    scenario = load_scenario(name_or_path, **kw)
    _check_before_start(scenario)
    return scenario


def _serve(args: argparse.Namespace) -> int:
    from srwbc_viz.viz.app import App

    if args.robot and args.scenario:
        raise SrwbcError("give --robot or --scenario, not both")
    scenario = args.robot or args.scenario or "free"
    _checked_scenario(scenario)
    app = App(
        host=args.host,
        port=args.port,
        scenario=str(scenario),
        sensing=args.sensing,
        record_dir=args.record_dir,
        api_port=args.api_port,
    )
    api = f"; commands from scripts on {app.remote.url}" if app.remote is not None else ""
    return _run_app(app, f"serving on {app.url}  (loop priority: {app.sim.priority}{api}; Ctrl-C to stop)")


def _run_app(app, banner: str) -> int:
    """Serve until Ctrl-C or SIGTERM (which stop cleanly, the loop process too)."""
    import signal

    signal.signal(signal.SIGTERM, lambda *_: app.request_stop())
    print(f"srwbc-viz: {banner}", flush=True)
    if app.exposure:
        print(f"srwbc-viz: WARNING: {app.exposure}", flush=True)
    try:
        app.run()
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0


def _replay(args: argparse.Namespace) -> int:
    from srwbc_viz.viz.app import App

    app = App(host=args.host, port=args.port, replay=args.file)
    return _run_app(app, f"replaying {args.file} ({app.sim.duration:.1f} s) on {app.url}  (Ctrl-C to stop)")


def _export(args: argparse.Namespace) -> int:
    from srwbc_viz.sim.recording import Recording, export

    if args.out is None and args.rerun is None:
        raise SrwbcError("export: give --out DIR (log.npz, metrics.json), --rerun OUT.rrd, or both")
    recording = Recording.load(args.file)
    for note in recording.notes:
        print(f"srwbc-viz: {note}", file=sys.stderr)
    if args.rerun is not None:
        from srwbc_viz.analysis.rerun_export import export_recording

        path = export_recording(recording, args.rerun)
        print(f"wrote {path} ({len(recording.frames)} frames; open it with: rerun {path})", file=sys.stderr)
    if args.out is None:
        return 0
    _log, metrics = export(recording, args.out, figures=not args.no_figures, progress=not args.quiet)
    print(json.dumps(metrics, indent=2))
    print(
        f"wrote {args.out}/log.npz, {args.out}/metrics.json (the recording's session rerun headless: "
        f"{recording.steps} steps, {len(recording.commands)} commands)",
        file=sys.stderr,
    )
    return 1 if metrics["diverged"] else 0


def _run(args: argparse.Namespace) -> int:
    from srwbc_viz.sim.headless import run_scenario
    from srwbc_viz.sweep.plan import load_with_settings

    scenario = load_with_settings(args.scenario, _settings(args.set), transition=args.transition)
    _check_before_start(scenario)
    if args.duration is not None and not args.duration > 0:
        raise SrwbcError(f"--duration must be > 0 s, got {args.duration}")
    frames = None
    if args.rerun is not None:
        from srwbc_viz.analysis.rerun_export import FrameRecorder, require_rerun

        require_rerun()  # before the run: a missing rerun-sdk is said at once
        frames = FrameRecorder()
    _log, metrics = run_scenario(
        scenario, args.out, duration=args.duration, sensing=args.sensing, progress=not args.quiet, on_step=frames
    )
    print(json.dumps(metrics, indent=2))
    print(f"wrote {args.out}/log.npz, {args.out}/metrics.json", file=sys.stderr)
    if frames is not None and frames.frames:
        from srwbc_viz.analysis.rerun_export import write_rrd
        from srwbc_viz.sim.runner import session_info

        info = session_info(frames.engine, scenario.name, "run")
        path = write_rrd(frames.array(), info, frames.engine.robot, args.rerun, name=scenario.name)
        print(f"wrote {path} ({len(frames.frames)} frames; open it with: rerun {path})", file=sys.stderr)
    return 1 if metrics["diverged"] else 0


def _compare(args: argparse.Namespace) -> int:
    from srwbc_viz import analysis
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.headless import run_many

    scenario = load_scenario(args.scenario)  # validate before starting workers
    out = Path(args.out)
    modes = TRANSITIONS
    jobs = [
        {"scenario": str(scenario.source), "transition": m, "out": str(out / m), "duration": args.duration}
        for m in modes
    ]
    results = run_many(jobs, workers=args.workers)
    logs = {m: analysis.load_log(out / m / "log.npz") for m in modes}
    mask = analysis.singular_mask(logs["smooth"])  # one set of singular intervals for every mode
    per_mode = {m: analysis.sim1_metrics(logs[m], mask) for m in modes}
    comparison = {
        "scenario": scenario.name,
        **analysis.comparison_metrics(per_mode),
        "diverged": {m: r["metrics"]["diverged"] for m, r in zip(modes, results, strict=True)},
    }
    analysis.figure_comparison(logs, out / "comparison.png")
    analysis.write_json(out / "comparison.json", comparison)
    print(json.dumps(comparison, indent=2))
    print(f"wrote {out}/comparison.png, {out}/comparison.json and one run per mode in {out}/<mode>/", file=sys.stderr)
    return 0


def _settings(texts: list[str]) -> dict:
    """``--set KEY=VALUE`` of a single run: one value per key."""
    from srwbc_viz.sweep.plan import parse_grid

    settings = {}
    for text in texts:
        grid = parse_grid(text)
        if len(grid.values) != 1:
            raise SrwbcError(f"--set {text}: a run takes one value per key (srwbc-viz sweep takes a grid)")
        if grid.key in settings:
            raise SrwbcError(f"--set {grid.key}: the key is given twice")
        settings[grid.key] = grid.values[0]
    return settings


def _sweep(args: argparse.Namespace) -> int:
    from srwbc_viz.sweep import execute, plan

    execute.require_ray()
    if args.cpus is not None and args.cpus < 1:
        raise SrwbcError(f"--cpus must be ≥ 1, got {args.cpus}")
    study = plan.make_plan(args.scenario, [plan.parse_grid(text) for text in args.grids], args.repeat)
    scenarios = plan.validate(study)  # every run's configuration, before anything runs
    where = f"the Ray cluster at {args.address}" if args.address else "a local Ray instance"
    print(
        f"{len(study.runs)} runs ({' × '.join(str(len(g.values)) for g in study.grids) or '1'} settings × "
        f"{len(study.scenarios)} scenario(s) × {study.repeat} repeat(s)) on {where}",
        file=sys.stderr,
    )
    result = execute.run_sweep(
        study,
        args.out,
        scenarios=scenarios,
        address=args.address,
        cpus=args.cpus,
        metrics_only=args.metrics_only,
        resume=args.resume,
    )
    counts = ", ".join(f"{n} {s}" for s, n in result.counts.items() if n)
    out = Path(args.out)
    print(
        f"{len(result.rows)} runs: {counts} ({result.ran} run now, {result.resumed} finished before) in "
        f"{result.wall_time_s:.1f} s (the runs {result.runs_time_s:.1f} s, after the kernels' warm-up and Ray's "
        f"start); wrote {out / 'results.parquet'}, {out / 'results.csv'}",
        file=sys.stderr,
    )
    if result.interrupted:
        print("interrupted: add --resume to the same command to continue", file=sys.stderr)
        return 130
    return 1 if result.counts.get("failed") else 0


def _sweep_report(args: argparse.Namespace) -> int:
    from srwbc_viz.sweep import execute, report

    execute.require_ray()
    constraints = report.Constraints(args.max_tau_rate, args.max_position_error, args.max_orientation_error)
    data = report.report(args.dir, constraints, tracking=args.tracking)
    return 0 if data["best"] is not None else 1


def _init(args: argparse.Namespace) -> int:
    from srwbc_viz.robot.init import init_robot

    result = init_robot(
        args.urdf,
        args.out,
        base=args.base,
        tcp=tuple(args.tcp or ()),
        lock=tuple(args.lock or ()),
        mimic=args.mimic,
        name=args.name,
        inertia=args.inertia,
    )
    print(f"wrote {result.robot}, {result.controller}, {result.scenario}")
    print(
        f"end-effectors: {', '.join(result.end_effectors)}; home from {result.home_from}"
        + (f"; locked {len(result.locked)} joints" if result.locked else "")
    )
    print(
        f"next: srwbc-viz check {result.scenario}   |   srwbc-viz serve --robot {result.robot}   |   "
        f"srwbc-viz run {result.scenario} --out runs/{Path(args.out).name}"
    )
    return 0


def _check(args: argparse.Namespace) -> int:
    from srwbc_viz.robot.check import check_scenario
    from srwbc_viz.scenario import load_scenario

    report = check_scenario(load_scenario(args.scenario))
    print(report.text())
    if report.errors:
        print(f"srwbc-viz: {report.errors[0]}", file=sys.stderr)
        return 2
    return 0


def _soak(args: argparse.Namespace) -> int:
    from srwbc_viz.perf.soak import main_soak

    return main_soak(args)


def _docs(args: argparse.Namespace) -> int:
    from srwbc_viz.docs_site import build, serve

    rc = build(args.out, strict=not args.lenient)
    if rc == 0:
        print(f"wrote the documentation site to {args.out}/index.html", file=sys.stderr)
    return serve(args.out, args.host, args.port) if rc == 0 and args.serve else rc


def _parser_serve(sub) -> None:
    s = sub.add_parser("serve", help="the interactive simulation in the browser (what app.py runs)")
    s.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080); a busy port is an error")
    s.add_argument(
        "--api-port",
        type=int,
        default=None,
        metavar="PORT",
        help="also take typed commands from scripts on http://127.0.0.1:PORT (srwbc_viz.viz.remote.Client; "
        "loopback only; default: off)",
    )
    s.add_argument(
        "--scenario",
        default=None,
        help="scenario to start with: a shipped one (free, sim1, sim2) or a path to a scenario .toml (default free)",
    )
    s.add_argument(
        "--robot",
        default=None,
        help="a robot.toml (e.g. written by `srwbc-viz init`): free play with its default hierarchy",
    )
    s.add_argument("--sensing", choices=("ideal", "observer"), default="ideal", help="external force sensing")
    s.add_argument(
        "--record-dir",
        default="recordings",
        help="where the page's Record button writes recordings (default: ./recordings)",
    )
    s.set_defaults(func=_serve)


def _parser_replay(sub) -> None:
    p = sub.add_parser("replay", help="serve a recording (the page's Record button) with a timeline")
    p.add_argument("file", help="a recording (.npz)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8080)
    p.set_defaults(func=_replay)


def _parser_export(sub) -> None:
    e = sub.add_parser("export", help="rerun a recording headless: log.npz and metrics.json as srwbc-viz run")
    e.add_argument("file", help="a recording (.npz)")
    e.add_argument("--out", default=None, help="output folder for log.npz and metrics.json (the session rerun)")
    e.add_argument("--rerun", default=None, metavar="OUT.rrd", help="the recording's frames as a Rerun file")
    e.add_argument("--no-figures", action="store_true", help="only the log and the metrics")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=_export)


def _parser_run(sub) -> None:
    r = sub.add_parser("run", help="run a scenario headless, as fast as possible; write log and metrics")
    r.add_argument("scenario", help="scenario name in static_config/scenarios (e.g. free, sim1, sim2) or a .toml path")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    r.add_argument(
        "--transition",
        choices=TRANSITIONS,
        default=None,
        help="transition mode (default: the scenario's controller setting): "
        + "; ".join(f"{m.name}: {m.summary}" for m in TRANSITION_MODES),
    )
    r.add_argument(
        "--sensing",
        choices=("ideal", "observer"),
        default="ideal",
        help="external forces for the controller: ideal, or τ_ext from a momentum observer",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one setting by its dotted key in the scenario file (as srwbc-viz sweep --set, one value)",
    )
    r.add_argument("--rerun", default=None, metavar="OUT.rrd", help="also a Rerun file: the run's frames every 10 ms")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_run)


def _parser_compare(sub) -> None:
    c = sub.add_parser("compare", help="run a scenario with smooth, hard and dls transitions and overlay them")
    c.add_argument("scenario", help="scenario name or path (e.g. sim1)")
    c.add_argument("--out", required=True, help="output directory")
    c.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    c.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    c.set_defaults(func=_compare)


def _parser_sweep(sub) -> None:
    w = sub.add_parser(
        "sweep",
        help="a parameter study: every combination of settings, run on Ray; one table of results",
        description="Run every combination of the grids (--set) × the scenarios × the repeats, one Ray task "
        "per run, each writing DIR/runs/<run id>/log.npz and metrics.json; then DIR/results.parquet and "
        "DIR/results.csv, one row per run (its settings, node, status and reason, metrics). Every run's "
        'configuration is validated before anything runs. Needs the extra: pip install -e ".[sweep]".',
    )
    w.add_argument("scenario", nargs="+", help="scenario names or .toml paths (e.g. sim1 sim2)")
    w.add_argument(
        "--set",
        dest="grids",
        action="append",
        default=[],
        metavar="KEY=VALUES",
        help="a grid of one setting, by its dotted key in the scenario file: controller.<param> and "
        "task.<name>.<param> override the controller file, other keys address the scenario's tables "
        "(scenario.duration, reference.platform_circle.radius). VALUES: START:STOP:COUNT (evenly "
        "spaced, ends included) or a list x,y,z (numbers, true/false or strings such as "
        "smooth,hard,dls). Repeat --set for more grids; the runs are their product",
    )
    w.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="N",
        help="run every combination N times with seeds 0..N-1: each run seeds NumPy's and Python's "
        "global random generators with its seed. The shipped scenarios draw no random numbers, so "
        "their repeats are identical simulations (they measure the spread of wall time and µs per "
        "step); default 1",
    )
    w.add_argument(
        "--address",
        default=None,
        help="join a running Ray cluster: ray://HOST:PORT (Ray Client), HOST:PORT of its head, or "
        "auto (the cluster started on this machine with ray start); default: start a local Ray "
        "instance. DIR must be at the same path on every node",
    )
    w.add_argument(
        "--cpus",
        type=int,
        default=None,
        metavar="N",
        help="at most N runs at once (and the local instance's CPUs); default: all CPUs",
    )
    w.add_argument("--metrics-only", action="store_true", help="keep each run's metrics.json only, no log.npz")
    w.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in DIR: runs whose metrics.json says ok or diverged are kept, the "
        "others (not run, interrupted, failed) run",
    )
    w.add_argument("--out", required=True, metavar="DIR", help="the study's folder")
    w.set_defaults(func=_sweep)


def _parser_sweep_report(sub) -> None:
    from srwbc_viz.analysis.catalog import tracking_metrics

    rep = sub.add_parser(
        "sweep-report",
        help="figures of a study, its Pareto front and the best settings under constraints",
        description="Draw each metric against each swept setting (DIR/report/vs_<key>.png) and the trade-off "
        "(DIR/report/tradeoff.png: max ‖dτ/dt‖ against a tracking error, one point per run, the Pareto "
        "front marked); print the front and the run with the lowest tracking error that meets the "
        "constraints (exit code 1 if none does).",
    )
    rep.add_argument("dir", help="a folder written by srwbc-viz sweep")
    rep.add_argument("--max-tau-rate", type=float, default=None, metavar="X", help="max ‖dτ/dt‖ ≤ X [N m/s]")
    rep.add_argument(
        "--max-position-error", type=float, default=None, metavar="MM", help="max TCP position error ≤ MM [mm]"
    )
    rep.add_argument(
        "--max-orientation-error",
        type=float,
        default=None,
        metavar="MRAD",
        help="max TCP orientation error ≤ MRAD [mrad]",
    )
    rep.add_argument(
        "--tracking",
        default="max_tcp_position_error",
        help="the tracking error of the trade-off and of 'best' (default max_tcp_position_error): one of "
        + ", ".join(tracking_metrics()),
    )
    rep.set_defaults(func=_sweep_report)


def _parser_init(sub) -> None:
    i = sub.add_parser("init", help="write robot.toml, controller.toml and a free-play scenario for a URDF robot")
    i.add_argument("urdf", help="the robot's URDF (not modified)")
    i.add_argument("--out", required=True, help="output folder")
    i.add_argument(
        "--base",
        choices=("fixed", "planar"),
        default="fixed",
        help="fixed: welded to the world, standing on the floor; planar: virtual x, y, yaw joints",
    )
    i.add_argument("--tcp", action="append", metavar="FRAME", help="an end-effector frame (repeat; default: found)")
    i.add_argument(
        "--lock",
        action="append",
        metavar="PATTERN",
        help="joints to freeze at home (fnmatch pattern, repeat), e.g. 'hand_*'",
    )
    i.add_argument("--mimic", choices=("follow", "lock"), default="follow", help="mimic joints (default follow)")
    i.add_argument(
        "--inertia",
        choices=("error", "placeholder"),
        default="error",
        help="links with mass but no valid inertia: an error, or a small placeholder",
    )
    i.add_argument("--name", default=None, help="robot name (default: the URDF's file name)")
    i.set_defaults(func=_init)


def _parser_check(sub) -> None:
    k = sub.add_parser("check", help="meshes, home, reflected masses at home, stability at 1 ms of a scenario")
    k.add_argument("scenario", help="scenario name, scenario .toml or robot.toml")
    k.set_defaults(func=_check)


def _parser_bench(sub) -> None:
    b = sub.add_parser("bench", help="controller timings (median and p99)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--steps", type=int, default=3000, help="controller steps to time (default 3000)")
    b.add_argument(
        "--scaling-steps",
        type=int,
        default=2000,
        help="steps per robot of controller_scaling_us (example-robot-data; default 2000; 0: skip)",
    )
    b.add_argument(
        "--loop-seconds",
        type=float,
        default=60.0,
        help="seconds of the realtime loop with a telemetry consumer (default 60; 0: skip)",
    )
    b.add_argument(
        "--ghost-seconds",
        type=float,
        default=30.0,
        help="seconds of the same with the ghost robot on, in hard truncation (default 30; 0: skip)",
    )
    b.add_argument(
        "--contact-seconds",
        type=float,
        default=30.0,
        help="seconds of the same in the contact scenario (self-collision and a table; default 30; 0: skip)",
    )
    b.add_argument(
        "--tiago-seconds",
        type=float,
        default=30.0,
        help="seconds of the same with TIAGo and its hands (n = 49, as srwbc-viz init sets it up; "
        "needs example-robot-data; default 30; 0: skip)",
    )
    b.add_argument(
        "--headless-seconds",
        type=float,
        default=5.0,
        help="simulated seconds of the headless speed run (default 5; 0: skip)",
    )
    b.add_argument(
        "--limits-steps",
        type=int,
        default=3000,
        help="steps per motion of controller_limits_us: the step without and with the limits, and TSID's with its "
        "bounds (default 3000; 0: skip)",
    )
    b.add_argument("--limits-rounds", type=int, default=3, help="alternating rounds of it (default 3)")
    b.add_argument(
        "--tsid-python",
        default=None,
        help="the Python of TSID's venv (default: $SRWBC_TSID_PYTHON, else build-tsid.sh's ~/.cache/tsid-peer/venv)",
    )
    b.set_defaults(func=_bench)


def _parser_soak(sub) -> None:
    k = sub.add_parser("soak", help="the app under load: websocket clients join, leave and act; what held up")
    k.add_argument("--clients", type=int, default=20, help="clients at once (default 20)")
    k.add_argument("--minutes", type=float, default=10.0, help="duration (default 10)")
    k.add_argument(
        "--warmup",
        type=float,
        default=None,
        help="seconds before the memory baseline (default: 20 %% of the run, at most 60)",
    )
    k.add_argument("--seed", type=int, default=1, help="of the clients' random choices (default 1)")
    k.add_argument("--json", action="store_true", help="print one JSON object")
    k.set_defaults(func=_soak)


def _parser_docs(sub) -> None:
    d = sub.add_parser("docs", help="build the documentation site (Sphinx; warnings are errors) and serve it")
    d.add_argument("--out", default="docs/_build/html", help="output folder (default: docs/_build/html)")
    d.add_argument("--serve", action="store_true", help="then serve it at http://HOST:PORT until Ctrl-C")
    d.add_argument("--host", default="127.0.0.1")
    d.add_argument("--port", type=int, default=8000)
    d.add_argument("--lenient", action="store_true", help="warnings do not fail the build")
    d.set_defaults(func=_docs)


def _verify(args: argparse.Namespace) -> int:
    from srwbc_viz.verify import verify

    overrides: dict = {"duration_scale": args.duration_scale} if args.duration_scale is not None else {}
    if args.experiments:
        overrides["experiments"] = args.experiments.split(",")
    if args.end_effectors:
        overrides["end_effectors"] = args.end_effectors.split(",")
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            raise SrwbcError(f"verify --set: expected KEY=VALUE, got {item!r}")
        try:
            overrides[key.strip()] = float(value)
        except ValueError:
            raise SrwbcError(f"verify --set {key}: expected a number, got {value!r}") from None
    data = verify(
        args.robot,
        args.out,
        sensing=args.sensing,
        overrides=overrides,
        address=args.address,
        workers=args.workers,
        loop_seconds=args.loop_seconds,
    )
    passed = sum(c["passed"] for c in data["claims"])
    n, skipped = len(data["claims"]), len(data["skipped"])
    print(f"{passed}/{n} claims hold; {skipped} skipped; report: {args.out}/report.md")
    return 0 if data["passed"] else 1


def _parser_verify(sub) -> None:
    v = sub.add_parser("verify", help="the paper's claims measured on a robot: report.md and claims.json")
    v.add_argument("robot", help="ROBOT_DIR/robot.toml (as `srwbc-viz init` writes it) or its folder")
    v.add_argument("--out", required=True, help="output directory")
    v.add_argument("--sensing", choices=("ideal", "observer", "both"), default="both", help="(default both)")
    v.add_argument(
        "--duration-scale", type=float, default=None, help="every experiment's times × this (short runs; default 1)"
    )
    v.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one [verify] setting (overrides robot.toml's), e.g. --set stretch_time=3",
    )
    v.add_argument("--end-effectors", default=None, help="comma-separated translation tasks to verify (default all)")
    v.add_argument(
        "--experiments", default=None, help="comma-separated subset of stretch,impedance,contact,paper (default all)"
    )
    v.add_argument("--address", default=None, help="run on this Ray cluster (as sweep --address); default: locally")
    v.add_argument("--workers", type=int, default=1, help="runs at once (local process pool or Ray); default 1")
    v.add_argument(
        "--loop-seconds", type=float, default=5.0, help="seconds of the live loop for its realtime factor (0: skip)"
    )
    v.set_defaults(func=_verify)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="srwbc-viz", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _parser_serve(sub)
    _parser_replay(sub)
    _parser_export(sub)
    _parser_run(sub)
    _parser_compare(sub)
    _parser_sweep(sub)
    _parser_sweep_report(sub)
    _parser_init(sub)
    _parser_check(sub)
    _parser_bench(sub)
    _parser_soak(sub)
    _parser_docs(sub)
    _parser_verify(sub)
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
