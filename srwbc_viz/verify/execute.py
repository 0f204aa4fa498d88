r"""``srwbc-viz verify ROBOT.toml``: the robot's facts, its experiments (:mod:`.plan`), their runs (locally, in
order or on a process pool, or on Ray with ``--address`` through the sweep's connection), the claims
(:mod:`.claims`) and the report (:mod:`.report`).

Layout of ``OUT``::

    scenarios/*.toml        every experiment as a scenario file (``srwbc-viz run`` reruns one as it is)
    runs/<experiment>/<sensing>/   log.npz and metrics.json of each run (``srwbc-viz run``'s files)
    report.md, *.png        the report and its figures
    claims.json             every claim, what was skipped and why, the choices, the robot's numbers
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from srwbc_viz.errors import SrwbcError

__all__ = ["run_job", "run_jobs", "verify"]

SENSINGS = {"ideal": ("ideal",), "observer": ("observer",), "both": ("ideal", "observer")}


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def run_job(job: dict) -> dict:
    """One run (plain data in and out, for a worker process or a Ray task): ``scenario`` (a path),
    ``transition`` (None: the file's), ``sensing``, ``out``. Writes ``log.npz`` and ``metrics.json`` into
    ``out``; returns the metrics."""
    import io

    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.headless import run_scenario

    scenario = load_scenario(job["scenario"], transition=job.get("transition"))
    _, metrics = run_scenario(
        scenario, job["out"], sensing=job["sensing"], progress=False, stream=io.StringIO(), figures=False
    )
    return metrics


def run_jobs(jobs: list[dict], address: str | None = None, workers: int = 1, stream=None) -> list[dict]:
    """Every job's metrics, in the order given: on Ray with ``address`` (the sweep's connection, at most
    ``workers`` at once), else locally (one after another, or a process pool of ``workers``)."""
    stream = stream or sys.stderr
    t0 = time.perf_counter()

    def progress(done: int) -> None:
        stream.write(f"\r  {done}/{len(jobs)} runs  {time.perf_counter() - t0:6.1f} s")
        stream.flush()

    results: list[dict | None] = [None] * len(jobs)
    progress(0)
    if address is not None:
        from srwbc_viz.sweep.execute import _connect, require_ray

        require_ray()
        import ray

        in_flight = _connect(address, workers if workers > 1 else None)
        task = ray.remote(num_cpus=1, max_retries=1)(run_job)
        try:
            pending: dict = {}
            queue = list(enumerate(jobs))
            done = 0
            while queue or pending:
                while queue and len(pending) < in_flight:
                    k, job = queue.pop(0)
                    pending[task.remote(job)] = k
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    results[pending.pop(ref)] = ray.get(ref)
                    done += 1
                    progress(done)
        finally:
            ray.shutdown()
    elif workers <= 1:
        for k, job in enumerate(jobs):
            results[k] = run_job(job)
            progress(k + 1)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(run_job, job): k for k, job in enumerate(jobs)}
            for done, future in enumerate(as_completed(futures), start=1):
                results[futures[future]] = future.result()
                progress(done)
    stream.write("\n")
    return results  # type: ignore[return-value]


def _controller_file(robot: Path) -> Path:
    from srwbc_viz.config import read_toml
    from srwbc_viz.scenario.loader import _default_controller

    return _default_controller(robot, read_toml(robot))


def _live_loop(home: Path, seconds: float) -> dict:
    """The realtime loop's own statistics over ``seconds`` (``srwbc-viz bench``'s loop on the robot at home)."""
    if seconds <= 0:
        return {"skipped": "--loop-seconds 0"}
    from srwbc_viz.perf.bench import bench_loop

    return bench_loop(seconds, scenario=str(home))


def verify(
    robot: str | Path,
    out: str | Path,
    sensing: str = "both",
    overrides: dict | None = None,
    address: str | None = None,
    workers: int = 1,
    loop_seconds: float = 5.0,
    stream=None,
) -> dict:
    """Build, run and judge the experiments of ``robot`` (its robot.toml); write the report into ``out``.

    Returns claims.json's content. Raises SrwbcError on bad input (one line: no end-effector task, a file
    that does not load).
    """
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.engine import Engine
    from srwbc_viz.verify import claims as C
    from srwbc_viz.verify.geometry import robot_facts
    from srwbc_viz.verify.plan import build_experiments, write_base
    from srwbc_viz.verify.report import write_report
    from srwbc_viz.verify.settings import read_settings

    stream = stream or sys.stderr
    robot = Path(robot).resolve()
    if robot.is_dir():
        robot = robot / "robot.toml"
    if not robot.is_file():
        raise SrwbcError(f"verify: no robot file {str(robot)!r} (give ROBOT_DIR/robot.toml, as init writes it)")
    out = Path(out).resolve()
    scenarios = out / "scenarios"
    settings = read_settings(robot, overrides)
    controller = _controller_file(robot)
    home = write_base(scenarios, robot, controller)
    engine = Engine(load_scenario(home))
    engine.step()  # the controller's thresholds δ set (its decomposition at the stretched arms reads them)
    facts = robot_facts(engine)
    experiments, skips = build_experiments(facts, settings, scenarios, robot, controller)
    sensings = SENSINGS[sensing]
    jobs, keys = [], []
    for exp in experiments:
        for sense in sensings:
            folder = out / "runs" / _slug(exp.name) / sense
            jobs.append({"scenario": str(exp.scenario), "transition": exp.transition, "sensing": sense,
                         "out": str(folder)})  # fmt: skip
            keys.append((exp.name, sense))
    stream.write(f"verify {facts.name}: {len(experiments)} experiments × {len(sensings)} sensing = {len(jobs)} runs\n")
    results = dict(zip(keys, run_jobs(jobs, address, workers, stream), strict=True))
    logs = {}
    from srwbc_viz.analysis.metrics import load_log

    for (name, sense), job in zip(keys, jobs, strict=True):
        path = Path(job["out"]) / "log.npz"
        logs[(name, sense)] = load_log(path) if path.is_file() else None
    all_claims: list[dict] = []
    numbers: dict = {}
    for sense in sensings:
        for ee in facts.end_effectors:
            runs = {e.transition: e for e in experiments if e.kind == "stretch" and e.task == ee.position_task}
            if not runs:
                continue
            got = C.stretch_claims(
                ee.position_task,
                {m: logs[(e.name, sense)] for m, e in runs.items()},
                {m: results[(e.name, sense)] for m, e in runs.items()},
                settings,
                sense,
            )
            all_claims += got[0]
            skips += got[1]
            numbers[(f"stretch {ee.position_task}", sense)] = got[2]
        for exp in experiments:
            if exp.kind in ("impedance", "contact"):
                judge = C.impedance_claims if exp.kind == "impedance" else C.contact_claims
                got = judge(exp, logs[(exp.name, sense)], results[(exp.name, sense)], facts, settings, sense)
                all_claims += got[0]
                skips += got[1]
                numbers[(exp.name, sense)] = got[2]
        paper = {e.transition or "sim2": logs[(e.name, sense)] for e in experiments if e.kind.startswith("paper")}
        if paper:
            got = C.paper_claims(paper, {}, settings, sense)
            all_claims += got[0]
            numbers[("paper", sense)] = got[1]
    timing = [r for (name, _s), r in results.items() if name.startswith("stretch") and not r["diverged"]]
    live = _live_loop(home, loop_seconds)
    robot_numbers = {
        "name": facts.name,
        "n": facts.n,
        "mass_kg": round(facts.mass, 3),
        "step_median_us": round(sorted(r["controller_step_us_median"] for r in timing)[len(timing) // 2], 1)
        if timing
        else None,
        "headless_speedup": round(sorted(r["speedup"] for r in timing)[len(timing) // 2], 3) if timing else None,
        "live_loop": live,
    }
    return write_report(
        out, facts, settings, experiments, skips, all_claims, numbers, logs, results, robot_numbers, sensings
    )
