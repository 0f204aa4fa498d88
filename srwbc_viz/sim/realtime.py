r"""The realtime loop in its own process: 1 kHz, paced to wall time; commands in, telemetry out.

Why a process: the GUI (viser scene updates, ~7 ms of Python for a URDF robot) would otherwise
share the GIL with the 1 kHz loop and make it miss ticks. The loop never waits for the GUI: it
writes telemetry frames into a shared-memory ring buffer (seqlock per slot) and reads commands from
a queue without blocking; the GUI may drop frames.

Pacing follows MuJoCo's viewer: simulated time tracks wall time × speed; when the loop falls behind
by more than MAX_SYNC_MISALIGN it re-synchronises (a *lag event*) instead of racing to catch up. A
tick that ends more than one period after its deadline is a *late tick*.
"""

from __future__ import annotations

import gc
import math
import multiprocessing as mp
import os
import queue
import time
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

from srwbc_viz.errors import SrwbcError
from srwbc_viz.sim import commands as C

__all__ = ["MAX_SYNC_MISALIGN", "SimProcess", "Telemetry", "TelemetryLayout"]

MAX_SYNC_MISALIGN = 0.05   # [s] behind wall time by more than this: re-sync and count a lag event
SPIN_BEFORE = 1.0          # [s] at normal or nice priority: sleep until this close to the deadline, then
                           # busy-wait. Measured here: a tick after a sleep runs ~1.5× slower (cold caches in
                           # the VM), so such a loop busy-waits on its core.
SPIN_BEFORE_FIFO = 3e-4    # [s] the same under SCHED_FIFO. A real-time task that never sleeps exceeds the
                           # kernel's real-time budget (sched_rt_runtime_us, 95 %) and is throttled for tens
                           # of ms each second: with a browser connected that made ~20 lag events a minute;
                           # sleeping between ticks made none (and the wake-up is immediate for FIFO).
TELEMETRY_PERIOD = 0.01    # [s] of simulated (or, when paused, wall) time between telemetry frames
RING_SLOTS = 1024          # frames of history (≈ 10 s at 100 Hz)
MAX_WRENCHES = 8
TIMING_WINDOW = 2000       # ticks in the running median/p99
WINDOW_STATS_PERIOD = 0.25  # [s] wall time between refreshes of that median/p99
HIST_BIN_US, HIST_BINS = 5.0, 4000  # whole-run tick-time histogram (0–20 ms)
STATUS_RUNNING, STATUS_PAUSED, STATUS_DIVERGED = 0, 1, 2
TRANSITION_CODES = {"smooth": 0, "hard": 1, "dls": 2}


@dataclass(frozen=True)
class TelemetryLayout:
    """Dimensions of a telemetry frame: joints n, stacked task coordinates msum, levels r, frames."""

    n: int
    msum: int
    r: int
    nframes: int

    def dtype(self) -> np.dtype:
        n, m, r, f, w = self.n, self.msum, self.r, self.nframes, MAX_WRENCHES
        return np.dtype([
            ("seq", "i8"), ("t", "f8"), ("wall", "f8"), ("tick", "i8"), ("status", "i8"), ("speed", "f8"),
            ("q", "f8", n), ("dq", "f8", n), ("tau", "f8", n), ("tau_rate", "f8"),
            ("sigma", "f8", m), ("act", "f8", m), ("err", "f8", m), ("fext", "f8", m),
            ("rank", "i8", r), ("delta", "f8", r), ("width", "f8", r), ("enabled", "i8", r),
            ("err_norm", "f8", r), ("refl_max", "f8", r), ("refl_limit", "f8", r), ("act_mean", "f8", r),
            ("max_refl_setting", "f8", r), ("width_ratio", "f8", r), ("target_override", "i8", r),
            ("frame_pos", "f8", (f, 3)), ("frame_rot", "f8", (f, 3, 3)),
            ("target_pos", "f8", (f, 3)), ("target_rot", "f8", (f, 3, 3)),
            ("wrench_active", "i8", w), ("wrench_pos", "f8", (w, 3)), ("wrench_force", "f8", (w, 3)),
            ("wrench_torque", "f8", (w, 3)), ("wrench_id", "S32", w),
            ("ctrl_us", "f8"), ("tick_us", "f8"), ("tick_median_us", "f8"), ("tick_p99_us", "f8"),
            ("rtf", "f8"), ("lag_events", "i8"), ("late_ticks", "i8"), ("transition", "i8"), ("nsc", "i8"),
            ("message", "S240"),
        ])

    @classmethod
    def of(cls, engine) -> TelemetryLayout:
        frames = _frame_names(engine)
        return cls(engine.n, engine.controller.msum, len(engine.controller.tasks), len(frames))


def _frame_names(engine) -> list[str]:
    from srwbc_viz.control.tasks import FrameTask

    return list(dict.fromkeys(t.frame for t in engine.controller.tasks if isinstance(t, FrameTask)))


class Telemetry:
    """A shared-memory ring of telemetry frames. The loop creates it (``create``), readers attach.

    Each slot carries a sequence number (seqlock): odd while being written. ``latest`` returns a
    consistent copy of the newest frame, ``since(k)`` the frames written after count k.
    """

    def __init__(self, layout: TelemetryLayout, name: str | None = None, create: bool = False):
        self.layout = layout
        self.dtype = layout.dtype()
        size = 8 + RING_SLOTS * self.dtype.itemsize
        if create:
            self.shm = shared_memory.SharedMemory(create=True, size=size)
        else:  # (the loop process shares its parent's resource tracker: attaching registers nothing new)
            self.shm = shared_memory.SharedMemory(name=name)
        self.name = self.shm.name
        self.count = np.ndarray((1,), dtype="i8", buffer=self.shm.buf, offset=0)
        self.ring = np.ndarray((RING_SLOTS,), dtype=self.dtype, buffer=self.shm.buf, offset=8)
        if create:
            self.count[0] = 0
            self.ring["seq"] = 0
        self._scratch = np.zeros((), dtype=self.dtype)

    # writer side
    def begin(self) -> np.ndarray:
        """The record to fill for the next frame (write into the returned scratch, then commit)."""
        return self._scratch

    def commit(self) -> None:
        k = int(self.count[0])
        slot = k % RING_SLOTS
        rec = self.ring[slot:slot + 1]
        rec["seq"] = 2 * k + 1
        self._scratch["seq"] = 2 * k + 1
        rec[0] = self._scratch
        rec["seq"] = 2 * k + 2
        self.count[0] = k + 1

    # reader side
    def _read(self, k: int) -> np.ndarray | None:
        slot = k % RING_SLOTS
        for _ in range(3):
            s1 = int(self.ring["seq"][slot])
            frame = self.ring[slot].copy()
            s2 = int(self.ring["seq"][slot])
            if s1 == s2 == 2 * k + 2:
                return frame
            if s1 > 2 * k + 2:
                return None  # overwritten
        return None

    def latest(self) -> np.ndarray | None:
        k = int(self.count[0])
        return self._read(k - 1) if k > 0 else None

    def since(self, start: int) -> tuple[list[np.ndarray], int]:
        """Frames with count ≥ start still in the ring, and the count to ask for next."""
        end = int(self.count[0])
        start = max(start, end - RING_SLOTS + 1)
        frames = [f for f in (self._read(k) for k in range(start, end)) if f is not None]
        return frames, end

    def close(self, unlink: bool = False) -> None:
        """Unmap; ``unlink`` removes the block (its creator does; a parent only after the loop died)."""
        del self.count, self.ring
        self.shm.close()
        if unlink:
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass


def fill_frame(rec: np.ndarray, engine, frames: list[str], status: int, speed: float, timing: dict,
               message: str = "") -> None:
    """Write the engine's latest state into a telemetry record."""
    ctrl = engine.controller
    last = engine.last
    rec["t"] = engine.t
    rec["wall"] = time.time()
    rec["status"] = status
    rec["speed"] = speed
    q, dq = engine.world.state()
    rec["q"] = q
    rec["dq"] = dq
    rec["tau_rate"] = engine.tau_rate
    if last is not None:
        d = last.diagnostics
        rec["tau"] = last.tau
        rec["sigma"] = d.sigma
        rec["act"] = d.activation
        rec["err"] = d.error
        rec["fext"] = last.f_ext
        rec["rank"] = d.rank
        rec["delta"] = d.threshold
        rec["width"] = d.width
        rec["refl_max"] = np.minimum(d.reflected_inertia_max, 1e30)
        rec["refl_limit"] = d.reflected_inertia_limit
        off = d.offsets
        rec["err_norm"] = np.sqrt(np.add.reduceat(d.error * d.error, off[:-1]))
        rec["act_mean"] = np.add.reduceat(d.activation, off[:-1]) / np.diff(off)
        rec["ctrl_us"] = last.controller_us
        active = np.zeros(MAX_WRENCHES, dtype="i8")
        for k, (wid, p, f, tq) in enumerate(last.wrenches[:MAX_WRENCHES]):
            active[k] = 1
            rec["wrench_pos"][k] = p
            rec["wrench_force"][k] = f
            rec["wrench_torque"][k] = tq
            rec["wrench_id"][k] = wid.encode()[:32]
        rec["wrench_active"] = active
    rec["enabled"] = [t.enabled for t in ctrl.tasks]
    rec["max_refl_setting"] = [t.max_reflected_inertia for t in ctrl.tasks]
    rec["width_ratio"] = [t.activation_width_ratio for t in ctrl.tasks]
    rec["target_override"] = [t.name in engine.targets for t in ctrl.tasks]
    for k, f in enumerate(frames):
        p, R = engine.world.link_pose(f)
        rec["frame_pos"][k] = p
        rec["frame_rot"][k] = R
        rec["target_pos"][k] = p
        rec["target_rot"][k] = R
    slot = {f: k for k, f in enumerate(frames)}
    for t in ctrl.tasks:
        if t.reference is None or getattr(t, "frame", None) not in slot:
            continue
        k = slot[t.frame]
        ref = t.reference.position
        if t.kind == "translation":
            rec["target_pos"][k] = ref
        elif t.kind == "rotation":
            rec["target_rot"][k] = ref
        elif t.kind == "platform_pose":
            rec["target_pos"][k][:2] = ref[:2]
            c, s = math.cos(ref[2]), math.sin(ref[2])
            rec["target_rot"][k] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    rec["tick_us"] = timing.get("tick_us", 0.0)
    rec["tick_median_us"] = timing.get("median", 0.0)
    rec["tick_p99_us"] = timing.get("p99", 0.0)
    rec["rtf"] = timing.get("rtf", 0.0)
    rec["lag_events"] = timing.get("lag_events", 0)
    rec["late_ticks"] = timing.get("late_ticks", 0)
    rec["tick"] = timing.get("ticks", 0)
    rec["transition"] = TRANSITION_CODES[ctrl.params.transition]
    rec["nsc"] = int(ctrl.params.null_space_compliance)
    rec["message"] = message.encode()[:240]


class _Loop:
    """State of the loop process."""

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
        _warm_up_outside_fifo(self.engine)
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
        self.layout = TelemetryLayout.of(self.engine)
        self.frames = _frame_names(self.engine)
        self.telemetry = Telemetry(self.layout, create=True)
        ctrl = self.engine.controller
        self.replies.put(("telemetry", self.telemetry.name, self.layout, {
            "scenario": self.scenario_name, "tasks": tuple(ctrl.task_names), "kinds": tuple(ctrl.kinds),
            "task_frames": tuple(getattr(t, "frame", None) for t in ctrl.tasks),
            "offsets": tuple(int(o) for o in ctrl.offsets), "joints": tuple(self.engine.robot.joint_names),
            "frames": tuple(self.frames), "robot": str(self.engine.scenario.robot.source)}))
        if old is not None:
            old.close(unlink=True)

    def handle(self, cmd) -> None:
        try:
            if isinstance(cmd, str):
                if cmd == "quit":
                    self.quit = True
                elif cmd == "stats":
                    self.replies.put(("stats", self.stats()))
                elif cmd == "reset_stats":
                    self.reset_stats()
                return
            if isinstance(cmd, C.Pause):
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
            self.replies.put(("ack", repr(cmd), True, ""))
        except C.CommandError as exc:
            self.replies.put(("ack", repr(cmd), False, str(exc)))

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
        rec = self.telemetry.begin()
        fill_frame(rec, self.engine, self.frames, status, self.speed, timing, self.message)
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
                self.publish(STATUS_DIVERGED if engine.diverged else STATUS_RUNNING)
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


def _warm_up_outside_fifo(engine) -> None:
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


def _raise_priority() -> str:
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


def _loop_main(scenario: str, sensing: str, speed: float, commands, replies) -> None:
    loop = None
    try:
        priority = _raise_priority()
        replies.put(("priority", priority))
        loop = _Loop(scenario, sensing, speed, commands, replies)
        loop.priority = priority
        gc.collect()
        gc.freeze()  # long-lived objects leave the collector: young-generation passes stay short
        loop.run()
    except BaseException as exc:  # report to the parent, then exit non-zero
        replies.put(("crashed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        raise
    finally:
        if loop is not None and loop.telemetry is not None:
            loop.telemetry.close(unlink=True)


class SimProcess:
    """Parent-side handle of the realtime loop process.

    Args:
        scenario: Scenario name or path.
        sensing: "ideal" or "observer".
        speed: Initial realtime factor target.
        start_timeout: Seconds to wait for the loop to come up.
    """

    def __init__(self, scenario: str = "free", sensing: str = "ideal", speed: float = 1.0,
                 start_timeout: float = 120.0):
        ctx = mp.get_context("spawn")
        self.commands = ctx.Queue()
        self.replies = ctx.Queue()
        self.process = ctx.Process(target=_loop_main, args=(scenario, sensing, speed, self.commands, self.replies),
                                   name="srwbc-sim-loop", daemon=True)
        self.telemetry: Telemetry | None = None
        self.info: dict = {}
        self.acks: deque = deque(maxlen=100)
        self.crash: str | None = None
        self.last_stats: dict | None = None
        self.priority = "unknown"
        self.process.start()
        deadline = time.time() + start_timeout
        while self.telemetry is None:
            self.poll(timeout=0.2)
            if self.crash:
                raise SrwbcError(f"simulation process failed to start: {self.crash}")
            if not self.process.is_alive():
                raise SrwbcError(f"simulation process exited with code {self.process.exitcode} while starting")
            if time.time() > deadline:
                self.close()
                raise SrwbcError("simulation process did not start in time")

    def poll(self, timeout: float = 0.0) -> list:
        """Read replies (acks, telemetry changes, crash reports); returns the acks read."""
        acks = []
        while True:
            try:
                msg = self.replies.get(timeout=timeout) if timeout else self.replies.get_nowait()
            except queue.Empty:
                break
            timeout = 0.0
            if msg[0] == "telemetry":
                _, name, layout, info = msg
                if self.telemetry is not None:
                    self.telemetry.close()
                self.telemetry = Telemetry(layout, name=name)
                self.info = {**info, "generation": self.info.get("generation", 0) + 1}
            elif msg[0] == "ack":
                acks.append(msg[1:])
                self.acks.append(msg[1:])
            elif msg[0] == "crashed":
                self.crash = msg[1]
            elif msg[0] == "stats":
                self.last_stats = msg[1]
            elif msg[0] == "priority":
                self.priority = msg[1]
        return acks

    def stats(self, timeout: float = 10.0) -> dict:
        """Whole-run loop statistics since the last ``reset_stats``."""
        self.last_stats = None
        self.send("stats")
        deadline = time.time() + timeout
        while self.last_stats is None and time.time() < deadline:
            self.poll(timeout=0.05)
        if self.last_stats is None:
            raise SrwbcError("no statistics from the simulation process")
        return self.last_stats

    def send(self, cmd) -> None:
        self.commands.put(cmd)

    def request(self, cmd, timeout: float = 10.0) -> tuple[bool, str]:
        """Send a command and wait for its acknowledgement: (accepted, reason)."""
        self.send(cmd)
        key = repr(cmd)
        deadline = time.time() + timeout
        while time.time() < deadline:
            for text, ok, reason in self.poll(timeout=0.05):
                if text == key:
                    return ok, reason
            if not self.alive:
                raise SrwbcError(self.death_message())
        raise SrwbcError(f"no answer to {key} within {timeout} s")

    @property
    def alive(self) -> bool:
        return self.process.is_alive()

    def death_message(self) -> str:
        self.poll()
        return (f"simulation process died (exit code {self.process.exitcode})"
                + (f": {self.crash}" if self.crash else ""))

    def latest(self) -> np.ndarray | None:
        self.poll()
        return self.telemetry.latest() if self.telemetry is not None else None

    def close(self) -> None:
        if self.process.is_alive():
            self.commands.put("quit")
            self.process.join(timeout=5)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=5)
        if self.telemetry is not None:  # the loop unlinks its block when it ends normally
            self.telemetry.close(unlink=self.process.exitcode not in (0, None))
            self.telemetry = None

    def __enter__(self) -> SimProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
