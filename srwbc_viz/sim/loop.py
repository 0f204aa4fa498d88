r"""The realtime loop: 1 kHz, paced to wall time; commands in, telemetry out (runs in the loop process,
see :mod:`srwbc_viz.sim.process`).

Pacing follows MuJoCo's viewer: simulated time tracks wall time × speed; when the loop falls behind
by more than MAX_SYNC_MISALIGN it re-synchronises (a *lag event*) instead of racing to catch up. A
tick that ends more than one period after its deadline is a *late tick*.
"""

from __future__ import annotations

import os
import queue
import time
from collections import deque
from typing import NamedTuple

import numpy as np

from srwbc_viz.errors import SrwbcError
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.telemetry import (
    STATUS_DIVERGED,
    STATUS_PAUSED,
    STATUS_RUNNING,
    SessionInfo,
    Telemetry,
    TelemetryLayout,
    pack,
)

__all__ = ["MAX_SYNC_MISALIGN", "Loop", "Stats", "TelemetryReady", "raise_priority", "warm_up_outside_fifo"]

MAX_SYNC_MISALIGN = 0.05   # [s] behind wall time by more than this: re-sync and count a lag event
SPIN_BEFORE = 1.0          # [s] at normal or nice priority: sleep until this close to the deadline, then
                           # busy-wait. Measured here: a tick after a sleep runs ~1.5× slower (cold caches in
                           # the VM), so such a loop busy-waits on its core.
SPIN_BEFORE_FIFO = 3e-4    # [s] the same under SCHED_FIFO. A real-time task that never sleeps exceeds the
                           # kernel's real-time budget (sched_rt_runtime_us, 95 %) and is throttled for tens
                           # of ms each second: with a browser connected that made ~20 lag events a minute;
                           # sleeping between ticks made none (and the wake-up is immediate for FIFO).
TELEMETRY_PERIOD = 0.01    # [s] of simulated (or, when paused, wall) time between telemetry frames
TIMING_WINDOW = 2000       # ticks in the running median/p99
WINDOW_STATS_PERIOD = 0.25  # [s] wall time between refreshes of that median/p99
HIST_BIN_US, HIST_BINS = 5.0, 4000  # whole-run tick-time histogram (0–20 ms)


class TelemetryReady(NamedTuple):
    """Loop → parent: a new telemetry ring (a new scenario or the first start) and its session."""

    name: str
    layout: TelemetryLayout
    info: SessionInfo


class Stats(NamedTuple):
    """Loop → parent: the whole-run statistics asked for by request ``request_id``."""

    request_id: int
    values: dict


class Loop:
    """The loop process's state: the engine, pacing, statistics, command handling, telemetry."""

    def __init__(self, scenario: str, sensing: str, speed: float, commands, replies):
        from srwbc_viz.sim.engine import Engine
        from srwbc_viz.sim.scenario import load_scenario

        self._Engine, self._load = Engine, load_scenario
        self.commands, self.replies = commands, replies
        self.sensing = sensing
        self.speed = speed
        self.engine = Engine(load_scenario(scenario), sensing=sensing)
        self.scenario_name = scenario
        self.paused = False
        self.pending_steps = 0
        self.message = ""
        self.telemetry: Telemetry | None = None
        self._new_telemetry()
        self.ticks = 0
        self.lag_events = 0
        self.late_ticks = 0
        self.tick_times: deque[float] = deque(maxlen=TIMING_WINDOW)
        self._window_stats = (0.0, 0.0)
        self._window_due = 0.0
        self.rtf_window: deque[tuple[float, float]] = deque(maxlen=200)
        self.quit = False
        self.restarted = False
        self.priority = "normal"
        warm_up_outside_fifo(self.engine)
        self.reset_stats()

    def reset_stats(self) -> None:
        """Whole-run statistics (for the benchmark): tick-time histogram, lag events, time."""
        self.hist = np.zeros(HIST_BINS, dtype=np.int64)
        self.stats0 = (time.perf_counter(), self.engine.t, self.ticks, self.lag_events, self.late_ticks)

    def stats(self) -> dict:
        wall0, sim0, ticks0, lag0, late0 = self.stats0
        wall = time.perf_counter() - wall0
        counts = np.cumsum(self.hist)
        total = int(counts[-1]) if len(counts) else 0

        def quantile(p: float) -> float:
            return float(np.searchsorted(counts, p * total) * HIST_BIN_US) if total else 0.0

        return {"priority": self.priority, "seconds": round(wall, 3), "sim_seconds": round(self.engine.t - sim0, 3),
                "realtime_factor": round((self.engine.t - sim0) / wall / self.speed, 4) if wall > 0 else 0.0,
                "ticks": self.ticks - ticks0, "tick_median_us": quantile(0.5), "tick_p99_us": quantile(0.99),
                "lag_events": self.lag_events - lag0, "late_ticks": self.late_ticks - late0}

    def _new_telemetry(self) -> None:
        old = self.telemetry
        engine = self.engine
        self.layout = TelemetryLayout.of(engine)
        self.telemetry = Telemetry(self.layout, create=True)
        ctrl = engine.controller
        info = SessionInfo(self.scenario_name, str(engine.scenario.robot.source), tuple(t.spec for t in ctrl.tasks),
                           tuple(int(o) for o in ctrl.offsets), tuple(engine.robot.joint_names), engine.anchors,
                           str(engine.scenario.source))
        self.replies.put(TelemetryReady(self.telemetry.name, self.layout, info))
        if old is not None:
            old.close(unlink=True)

    def handle(self, request: C.Request) -> None:
        """Apply one request and answer it with an Ack of the same id (GetStats: with Stats)."""
        if not isinstance(request, C.Request):
            return
        cmd = request.command
        try:
            if isinstance(cmd, C.Quit):
                self.quit = True
            elif isinstance(cmd, C.GetStats):
                self.replies.put(Stats(request.id, self.stats()))
                return
            elif isinstance(cmd, C.ResetStats):
                self.reset_stats()
            elif isinstance(cmd, C.Pause):
                self.paused = True
            elif isinstance(cmd, C.Resume):
                if self.engine.diverged:
                    raise C.CommandError("the simulation diverged; reset it first")
                self.paused = False
            elif isinstance(cmd, C.SingleStep):
                if not (isinstance(cmd.count, int) and 1 <= cmd.count <= 10000):
                    raise C.CommandError(f"step count must be an integer in 1..10000, got {cmd.count!r}")
                self.paused = True
                self.pending_steps += cmd.count
            elif isinstance(cmd, C.SetSpeed):
                f = float(cmd.factor)
                if not C.SPEED_RANGE[0] <= f <= C.SPEED_RANGE[1]:
                    lo, hi = C.SPEED_RANGE
                    raise C.CommandError(f"speed must be in [{lo}, {hi}], got {cmd.factor!r}")
                self.speed = f
            elif isinstance(cmd, C.LoadScenario):
                try:
                    scenario = self._load(cmd.scenario)
                    engine = self._Engine(scenario, sensing=self.sensing)
                except SrwbcError as exc:
                    raise C.CommandError(str(exc)) from None
                self.engine = engine
                self.scenario_name = cmd.scenario
                self.message = ""
                self.restarted = True
                self._new_telemetry()
            elif isinstance(cmd, C.Command):
                self.engine.apply(cmd)
                if isinstance(cmd, C.Reset):
                    self.message = ""
                    self.restarted = True
            else:
                raise C.CommandError(f"not a command: {cmd!r}")
            self.replies.put(C.Ack(request.id, True))
        except C.CommandError as exc:
            self.replies.put(C.Ack(request.id, False, str(exc)))

    def publish(self, status: int) -> None:
        now = time.perf_counter()
        if now >= self._window_due or not self.tick_times:
            # median and p99 of the last TIMING_WINDOW ticks: ~0.2 ms of NumPy on a deque, so refreshed
            # a few times a second rather than on every publishing tick (it would show in tick p99)
            times = np.fromiter(self.tick_times, dtype=float) if self.tick_times else np.zeros(1)
            self._window_stats = (float(np.median(times)), float(np.percentile(times, 99)))
            self._window_due = now + WINDOW_STATS_PERIOD
        rtf = 0.0
        if len(self.rtf_window) >= 2:
            (w0, s0), (w1, s1) = self.rtf_window[0], self.rtf_window[-1]
            rtf = (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0
        timing = {"tick_us": self.tick_times[-1] if self.tick_times else 0.0, "median": self._window_stats[0],
                  "p99": self._window_stats[1], "rtf": rtf, "lag_events": self.lag_events,
                  "late_ticks": self.late_ticks, "ticks": self.ticks}
        pack(self.telemetry.begin(), self.engine.snapshot(), status, self.speed, timing, self.message)
        self.telemetry.commit()

    def run(self) -> None:
        dt = self.engine.dt
        spin = SPIN_BEFORE_FIFO if self.priority.startswith("SCHED_FIFO") else SPIN_BEFORE
        wall0 = time.perf_counter()
        sim0 = self.engine.t
        next_publish = 0.0       # in simulated time while running
        next_publish_wall = 0.0  # in wall time while paused
        while not self.quit:
            # commands, never blocking
            while True:
                try:
                    self.handle(self.commands.get_nowait())
                except queue.Empty:
                    break
            engine = self.engine
            if self.restarted:  # reset or new scenario: simulated time jumped back to 0
                self.restarted = False
                wall0, sim0 = time.perf_counter(), engine.t
                next_publish = engine.t
                self.rtf_window.clear()
            stepping = (not self.paused or self.pending_steps > 0) and not engine.diverged
            if not stepping:
                status = STATUS_DIVERGED if engine.diverged else STATUS_PAUSED
                now = time.perf_counter()
                if now >= next_publish_wall:
                    self.publish(status)
                    next_publish_wall = now + TELEMETRY_PERIOD
                time.sleep(0.002)
                wall0, sim0 = time.perf_counter(), engine.t
                next_publish = engine.t
                continue
            t_start = time.perf_counter()
            engine.step()
            self.ticks += 1
            if self.pending_steps > 0:
                self.pending_steps -= 1
            if engine.diverged:
                self.message = f"paused: {engine.diverged}"
                self.paused = True
            if engine.t >= next_publish or engine.diverged or (self.pending_steps == 0 and self.paused):
                # single steps of a paused simulation are published as paused (it does not run on)
                self.publish(STATUS_DIVERGED if engine.diverged else STATUS_PAUSED if self.paused else STATUS_RUNNING)
                next_publish = engine.t + TELEMETRY_PERIOD
            t_end = time.perf_counter()
            tick_us = (t_end - t_start) * 1e6
            self.tick_times.append(tick_us)
            self.hist[min(int(tick_us / HIST_BIN_US), HIST_BINS - 1)] += 1
            self.rtf_window.append((t_end, engine.t))
            if self.paused:
                continue
            # pacing: simulated time follows wall time × speed
            target = wall0 + (engine.t - sim0) / self.speed
            lag = t_end - target
            if lag > MAX_SYNC_MISALIGN:
                self.lag_events += 1
                wall0, sim0 = t_end, engine.t
                continue
            if lag > dt:
                self.late_ticks += 1
            remaining = target - time.perf_counter()
            if remaining > spin:
                time.sleep(remaining - spin)
            while time.perf_counter() < target:
                pass


def warm_up_outside_fifo(engine) -> None:
    """Engine.warm_up at normal scheduling: a compile of tens of seconds under SCHED_FIFO would hold a
    core against the GUI and the browser (up to the kernel's 95 % real-time budget)."""
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    except (OSError, AttributeError):
        policy = param = None
    fifo = policy is not None and policy == getattr(os, "SCHED_FIFO", None)
    if fifo:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        engine.warm_up()
    finally:
        if fifo:
            os.sched_setscheduler(0, os.SCHED_FIFO, param)


def raise_priority() -> str:
    """Best effort: ask the OS to prefer the loop over the GUI and the browser. ``SRWBC_LOOP_PRIORITY``
    = ``fifo`` (default: SCHED_FIFO 10, else nice -10), ``nice`` (nice -10) or ``normal``. Both need
    privileges (root or CAP_SYS_NICE); without them the loop runs at normal priority. Returns what was
    obtained."""
    policy = os.environ.get("SRWBC_LOOP_PRIORITY", "fifo")
    if policy == "fifo":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            return "SCHED_FIFO 10"
        except (OSError, AttributeError):
            pass
    if policy in ("nice", "fifo"):
        try:
            os.setpriority(os.PRIO_PROCESS, 0, -10)
            return "nice -10"
        except (OSError, AttributeError):
            pass
    return "normal"
