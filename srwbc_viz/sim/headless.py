"""Headless runs: a scenario as fast as the machine goes, with a log and metrics.

``log.npz`` keys (see docs/runs.md): ``t`` (T), ``q`` (T×n), ``dq``, ``tau`` (T×n), ``task_names`` (r),
``joint_names`` (n), ``tau_rate`` (T, ‖dτ/dt‖ of the upper body), ``tau_ext`` (T×n), and per level
i = 1..r: ``err_i`` (T×mᵢ task error x̃ᵢ), ``act_i`` (activations, descending σ, 0 beyond the rank),
``sigma_i``, ``fext_i`` (external force collocated to task i), ``delta_i`` (T, effective threshold δᵢ),
``enabled_i`` (T), ``stiffness_i``/``damping_i`` (mᵢ, diagonals of K̄ᵢ, D̄ᵢ at the end of the run),
``coords_i`` (mᵢ names of the task coordinates), ``task_kinds`` (r) and ``platform_joints`` (the
velocity-controlled joints). ``metrics.json`` adds the scenario's figures and numbers
(:mod:`srwbc_viz.analysis`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from srwbc_viz.scenario import Scenario
from srwbc_viz.sim import quantities
from srwbc_viz.sim.commands import CommandError
from srwbc_viz.sim.engine import Engine

__all__ = ["CommandSchedule", "LogRecorder", "run_many", "run_scenario", "write_json_atomically"]


class LogRecorder:
    """Collects what the log keeps, one row per control step (preallocated): every declared quantity with a
    ``log`` key (:mod:`srwbc_viz.sim.quantities`), evaluated on the engine's last step."""

    def __init__(self, engine: Engine, steps: int):
        from srwbc_viz.sim.telemetry import TelemetryLayout

        sizes = quantities.sizes_of(TelemetryLayout.of(engine))
        self.engine = engine
        self.k = 0
        writers = quantities.log_writers()
        kept = [q for q in writers if q.fresh or not q.shape]  # (a scalar is immutable: kept as it is)
        copied = [q for q in writers if q not in kept]
        self._dims = {q.name: (q.dims(sizes), q.dtype) for q in writers}
        self.series = {q.name: np.zeros((steps, *q.dims(sizes)), dtype=q.dtype) for q in copied}
        self._kept = {q.name: [] for q in kept}
        # appending a reference costs ~0.05 µs where copying into a row costs 0.2–0.5 µs (23 series a step)
        self._appends = [(self._kept[q.name].append, q.source) for q in kept]
        self._writers = [(self.series[q.name], q.source) for q in copied]
        self._sample = quantities.Sample(engine=engine)

    def add(self) -> None:
        k = self.k
        s = self._sample
        s.step = self.engine.last
        for append, source in self._appends:
            append(source(s))
        for column, source in self._writers:
            column[k] = source(s)
        self.k += 1

    def _series(self) -> dict[str, np.ndarray]:
        out = {name: data[: self.k] for name, data in self.series.items()}
        for name, values in self._kept.items():
            dims, dtype = self._dims[name]
            out[name] = np.array(values, dtype=dtype).reshape((len(values), *dims))
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        ctrl = self.engine.controller
        out = quantities.log_arrays(self._series(), ctrl.offsets)
        out.update(
            task_names=np.array(ctrl.task_names),
            task_kinds=np.array(ctrl.kinds),
            joint_names=np.array(self.engine.robot.joint_names),
            platform_joints=np.array(self.engine.world.platform_joints, dtype=str),
            contact_links=np.array(self.engine.contact_reader.links, dtype=str),  # the rows of contact_wrench
        )
        for i, task in enumerate(ctrl.tasks):
            K, D = ctrl.gains(i)
            out[f"stiffness_{i + 1}"] = np.diag(K).copy()
            out[f"damping_{i + 1}"] = np.diag(D).copy()
            out[f"coords_{i + 1}"] = np.array(task.coordinate_names)
        return out


class CommandSchedule:
    """(step, command) pairs, as a session's log holds them, applied before their control step.

    ``refused`` names those the engine refused (a rerun of a live session refuses none unless its files
    changed); ``given`` counts those applied or refused so far."""

    def __init__(self, commands):
        self.pending = sorted(commands, key=lambda c: c[0])
        self.given = 0
        self.refused: list[str] = []

    def apply_due(self, engine: Engine, step: int) -> None:
        """Apply every command due before control step ``step``."""
        pending = self.pending
        while self.given < len(pending) and pending[self.given][0] <= step:
            cmd = pending[self.given][1]
            try:
                engine.apply(cmd)
            except CommandError as exc:
                self.refused.append(f"step {step}: {type(cmd).__name__} refused: {exc}")
            self.given += 1


def _progress(fraction: float, wall: float, stream) -> None:
    width = 40
    filled = round(width * fraction)
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * fraction:5.1f}%  {wall:6.1f} s")
    stream.flush()


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    duration: float | None = None,
    sensing: str = "ideal",
    progress: bool = True,
    stream=None,
    *,
    figures: bool = True,
    save_log: bool = True,
    save_metrics: bool = True,
    steps: int | None = None,
    commands: list | None = None,
    on_step=None,
) -> tuple[dict, dict]:
    """Run a scenario headless; with ``out_dir``, analyse it and write ``log.npz``, ``metrics.json`` and
    the figures there (each can be left out: a parameter study keeps the metrics, writes them itself).

    ``steps`` (instead of a duration) and ``commands``, (step, command) pairs applied before control step
    ``step`` as a live session's log holds them, rerun a recorded session (:mod:`srwbc_viz.sim.recording`).
    ``on_step(engine)`` runs after each step (e.g. a frame recorder for ``run --rerun``).

    Returns (log arrays, metrics). Stops early, with ``diverged`` set in the metrics, if the
    simulation diverges. ``metrics.json`` is written last and atomically (a complete file or none).
    """
    stream = stream or sys.stderr
    engine = Engine(scenario, sensing=sensing)
    duration = scenario.duration if duration is None else duration
    if steps is None:
        steps = round(duration / engine.dt)
    else:
        duration = steps * engine.dt
    schedule = CommandSchedule(commands or [])
    recorder = LogRecorder(engine, steps)
    ctrl_us = np.zeros(steps)
    wall0 = time.perf_counter()
    last_report = 0.0
    for k in range(steps):
        schedule.apply_due(engine, k)
        if engine.diverged:
            break
        engine.step()
        recorder.add()
        ctrl_us[k] = engine.last.controller_us
        if on_step is not None:
            on_step(engine)
        if engine.diverged:
            break
        if progress and (k % 200 == 0 or k == steps - 1):
            now = time.perf_counter() - wall0
            if now - last_report > 0.2 or k == steps - 1:
                _progress((k + 1) / steps, now, stream)
                last_report = now
    wall = time.perf_counter() - wall0
    if progress:
        stream.write("\n")
    log = recorder.arrays()
    done = recorder.k
    metrics = {
        "scenario": scenario.name,
        "transition": engine.controller.params.transition,
        "sensing": sensing,
        "sim_time_s": round(float(done * engine.dt), 6),
        "wall_time_s": round(wall, 3),
        "speedup": round(done * engine.dt / wall, 3) if wall > 0 else None,
        "diverged": engine.diverged is not None,
        "divergence": engine.diverged,
        "controller_step_us_median": round(float(np.median(ctrl_us[:done])), 1) if done else None,
        "max_tau_rate_upper_body": round(float(log["tau_rate"][1:].max()), 3) if done > 1 else 0.0,
    }
    if commands is not None:
        metrics["commands_applied"] = schedule.given - len(schedule.refused)
        metrics["commands_refused"] = schedule.refused
    metrics.update(quantities.metrics(log))  # the declared reductions
    if engine.last is not None:
        metrics.update(quantities.final_values(quantities.Sample(step=engine.last, engine=engine)))
    if out_dir is not None:
        from srwbc_viz import analysis

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if save_log:
            np.savez_compressed(out / "log.npz", **log)
        reference = None
        if scenario.counterfactual_without and not engine.diverged:
            if progress:
                stream.write(f"counterfactual run without {', '.join(scenario.counterfactual_without)}:\n")
            reference, _ = run_scenario(
                scenario.without_wrenches(scenario.counterfactual_without),
                out / "counterfactual",
                duration=duration,
                sensing=sensing,
                progress=progress,
                stream=stream,
                figures=figures,
                save_log=save_log,
                steps=steps if commands is not None else None,
                commands=commands,
            )
        if done > 1:
            metrics.update(analysis.report(log, out, scenario.name, reference, figures=figures))
        if save_metrics:
            write_json_atomically(out / "metrics.json", metrics)
    return log, metrics


def write_json_atomically(path: Path, data: dict) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file and a rename: a reader (or a run
    killed half way) finds the complete file or none."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as f:
        f.write(json.dumps(data, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _run_job(job: dict) -> dict:
    """One headless run in a worker process (arguments are plain data)."""
    import io

    from srwbc_viz.scenario import load_scenario

    scenario = load_scenario(job["scenario"], transition=job.get("transition"), controller=job.get("controller"))
    _log, metrics = run_scenario(
        scenario, job.get("out"), duration=job.get("duration"), progress=False, stream=io.StringIO()
    )
    return {**job, "metrics": metrics}


def run_many(jobs: list[dict], workers: int = 2, stream=None) -> list[dict]:
    """Run several headless jobs in a process pool (one process per core), with a progress bar.

    Each job: ``{"scenario", "transition"?, "controller"?: overrides, "out"?, "duration"?}``. Returns
    the jobs with their ``metrics``, in the order given.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    stream = stream or sys.stderr
    results: list[dict | None] = [None] * len(jobs)
    wall0 = time.perf_counter()
    _progress(0.0, 0.0, stream)
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(_run_job, job): k for k, job in enumerate(jobs)}
        for done, future in enumerate(as_completed(futures), start=1):
            results[futures[future]] = future.result()
            _progress(done / len(jobs), time.perf_counter() - wall0, stream)
    stream.write("\n")
    return results  # type: ignore[return-value]
