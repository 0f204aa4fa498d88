r"""Recording a live run from the page, and serving a recording with a timeline (``srwbc-viz replay``).

:class:`SessionRecorder` keeps the telemetry frames the GUI reads while *Record* is on; on *Stop* it asks the loop
for the session's log (:class:`~srwbc_viz.sim.loop.SessionLog`: every command the engine applied since the
session started, with its control step) and writes both to one file (:mod:`srwbc_viz.sim.recording`).

:class:`ReplaySource` stands in for the loop process's supervisor: the app reads its frames as it reads the
live telemetry, so every panel, plot, ellipsoid and the 3D scene show the recorded moment; commands are
refused (a recording is not changed by watching it). The playhead advances with wall time × speed while
playing; :class:`TimelinePanel` plays, pauses, sets the speed and seeks by dragging.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import viser

from srwbc_viz.errors import SrwbcError
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.recording import Recording, from_session
from srwbc_viz.viz.plots import PLOT_WINDOW

__all__ = ["RECORD_DIR", "ReplaySource", "SessionRecorder", "TimelinePanel", "as_recorded"]

RECORD_DIR = Path("recordings")
MAX_RECORDED_FRAMES = 360_000  # 1 h at the telemetry's 100 Hz (~2 kB a frame on the default robot)
LOG_TIMEOUT = 10.0  # [s] waiting for the loop's answer to GetSessionLog


class SessionRecorder:
    """The page's Record button: frames while on, the session's log on stop, one file.

    Args:
        sim: The loop's supervisor (``send``, ``answer``, ``telemetry``, ``info``).
        folder: Where recordings are written.
    """

    def __init__(self, sim, folder: Path = RECORD_DIR):
        self.sim = sim
        self.folder = Path(folder)
        self.frames: list[np.ndarray] = []
        self.recording = False
        self.session: str | None = None
        self._request: int | None = None
        self._asked = 0.0
        self.status = ""
        self.saved: Path | None = None  # the last file written

    def start(self) -> None:
        self.frames = []
        self.recording = True
        self.session = self.sim.info.session if self.sim.info is not None else None
        self.saved = None
        self.status = "recording…"

    def add(self, frames: list[np.ndarray], session: str | None) -> None:
        """The frames the GUI read (its own session's)."""
        if not self.recording:
            return
        if session != self.session:  # the scenario was switched (or the loop restarted): a new session
            self.recording = False
            self.status = "recording stopped: the session ended (scenario switched or the loop restarted)"
            self.frames = []
            return
        self.frames.extend(frames)
        if len(self.frames) > MAX_RECORDED_FRAMES:
            self.stop()

    def stop(self) -> None:
        """Ask the loop for the session's log; :meth:`poll` writes the file when it comes."""
        if not self.recording:
            return
        self.recording = False
        self._request = self.sim.send(C.GetSessionLog(), session=self.session)
        self._asked = time.monotonic()
        self.status = "saving…"

    def poll(self) -> Path | None:
        """Write the recording once the log came; returns its path then (else None)."""
        if self._request is None:
            return None
        log = self.sim.answer(self._request)
        if log is None:
            if time.monotonic() - self._asked > LOG_TIMEOUT:
                self._request = None
                self.status = "not saved: the loop did not send the session's log"
            return None
        self._request = None
        if isinstance(log, C.Ack):  # refused (the session ended meanwhile)
            self.status = f"not saved: {log.reason}"
            return None
        try:
            recording = from_session(log, self.frames, self.sim.telemetry.layout, 0.001)
            stamp = time.strftime("%Y%m%d-%H%M%S")
            path = recording.save(self.folder / f"{Path(log.name).stem}-{stamp}.npz")
        except (SrwbcError, OSError) as exc:
            self.status = f"not saved: {exc}"
            return None
        self.frames = []
        self.saved = path
        self.status = (
            f"saved {path} ({recording.duration:.1f} s, {len(recording.commands)} commands); `srwbc-viz replay {path}`"
        )
        return path


class _ReplayTelemetry:
    """The recording's frames up to the playhead, read like the live ring (``since``, ``latest``)."""

    def __init__(self, source: ReplaySource):
        self.source = source
        self.layout = source.recording.layout

    def latest(self) -> np.ndarray | None:
        frames = self.source.frames
        return frames[self.source.position].copy() if len(frames) else None

    def since(self, start: int) -> tuple[list[np.ndarray], int]:
        src = self.source
        end = src.position + 1
        start = max(start, src.window_start)
        return [src.frames[k].copy() for k in range(start, end)], end


def as_recorded(scenario, layout):
    """The scenario with the hierarchy its recording has: a recording made before the shipped hierarchies got
    their limit levels (issue 22: joint limits, self-collision) has its levels without them; any other
    difference is an error naming both."""
    import dataclasses

    tasks = scenario.controller.tasks
    if len(tasks) == layout.r:
        return scenario
    kept = tuple(t for t in tasks if not t.kind_class.zero_reference)  # (the limit levels)
    if len(kept) != layout.r:
        raise SrwbcError(
            f"the recording has {layout.r} levels, its scenario's hierarchy now {len(tasks)}: it cannot be replayed"
        )
    controller = dataclasses.replace(scenario.controller, tasks=kept)
    return dataclasses.replace(scenario, controller=controller)


class ReplaySource:
    """A recording served like the live simulation (the part of the supervisor's interface the app uses).

    A seek makes a new *session* for the app (it forgets its plots and draws the window before the new
    position), so that the plots never mix two moments.
    """

    def __init__(self, recording: Recording):
        from srwbc_viz.scenario import load_scenario
        from srwbc_viz.sim.engine import Engine
        from srwbc_viz.sim.loop import session_info

        if recording.frames is None or len(recording.frames) == 0:
            raise SrwbcError("the recording holds no frames")
        self.recording = recording
        self.frames = recording.frames
        self.t = self.frames["t"].astype(float)
        engine = Engine(as_recorded(load_scenario(recording.scenario), recording.layout), sensing=recording.sensing)
        self._info0 = session_info(engine, recording.name or recording.scenario, "replay-0")
        if tuple(engine.robot.joint_names) and len(self.frames[0]["q"]) != engine.n:
            raise SrwbcError("the recording's robot has another number of joints than its robot file now")
        self._sessions = itertools.count(1)
        self.info = replace(self._info0, generation=0)
        self.telemetry = _ReplayTelemetry(self)
        self.position = 0
        self.window_start = 0
        self.playing = False
        self.speed = 1.0
        self._clock: tuple[float, float] | None = None  # (wall, simulated) when playing started
        self.notice = ""
        self.state = "replay"
        self.restarts = 0
        self.priority = "replay"

    # ---- the supervisor's interface
    def poll(self) -> list:
        if self.playing and self._clock is not None:
            wall0, t0 = self._clock
            target = t0 + (time.monotonic() - wall0) * self.speed
            k = int(np.searchsorted(self.t, target, side="right")) - 1
            if k >= len(self.t) - 1:
                k, self.playing = len(self.t) - 1, False
            self.position = max(self.position, k)
        return []

    def send(self, cmd: C.Command, session: str | None = None) -> int:
        raise C.CommandError("this is a replay of a recording: nothing can be changed (srwbc-viz replay)")

    def answer(self, request_id: int):
        return None

    def close(self) -> None:
        pass

    # ---- the timeline
    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def time(self) -> float:
        return float(self.t[self.position])

    def play(self) -> None:
        if self.position >= len(self.t) - 1:
            self.seek(float(self.t[0]))
        self.playing = True
        self._clock = (time.monotonic(), self.time)

    def pause(self) -> None:
        self.playing = False

    def set_speed(self, speed: float) -> None:
        self.speed = float(speed)
        if self.playing:
            self._clock = (time.monotonic(), self.time)

    def seek(self, t: float) -> None:
        """Jump to the last frame at or before simulated time t (a new session for the app's plots)."""
        k = int(np.clip(np.searchsorted(self.t, float(t), side="right") - 1, 0, len(self.t) - 1))
        self.position = k
        self.window_start = int(np.searchsorted(self.t, self.t[k] - PLOT_WINDOW, side="left"))
        self.info = replace(self._info0, session=f"replay-{next(self._sessions)}")
        if self.playing:
            self._clock = (time.monotonic(), self.time)


class TimelinePanel:
    """Tab *Replay*: play, pause, speed, and the time slider (drag to seek)."""

    def __init__(self, server: viser.ViserServer, tab, guard, source: ReplaySource, path: str):
        gui = server.gui
        self.source, self.guard = source, guard
        t0, t1 = float(source.t[0]), float(source.t[-1])
        with tab:
            gui.add_markdown(
                f"**Replay** of `{path}` ({source.duration:.1f} s, {len(source.recording.commands)} commands)"
            )
            buttons = gui.add_button_group("Playback", ("Play", "Pause"))
            self.speed = gui.add_slider("Speed", min=0.1, max=4.0, step=0.1, initial_value=1.0)
            self.time = gui.add_slider("Time [s]", min=t0, max=max(t1, t0 + 0.01), step=0.01, initial_value=t0)
            self.status = gui.add_markdown("")

        def on_button(event) -> None:
            (source.play if event.target.value == "Play" else source.pause)()

        def on_speed(event) -> None:
            if event.client is not None:
                source.set_speed(self.speed.value)

        def on_time(event) -> None:
            if event.client is not None:
                guard.mark_edited(self.time)
                source.seek(self.time.value)

        guard.listen(buttons.on_click, on_button, "replay buttons")
        guard.listen(self.speed.on_update, on_speed, "replay speed")
        guard.listen(self.time.on_update, on_time, "replay time")

    def show(self) -> None:
        src = self.source
        self.guard.sync(self.time, round(src.time, 2))
        state = "playing" if src.playing else "paused"
        self.status.content = f"{state} · t = {src.time:.3f} s of {float(src.t[-1]):.3f} s · speed {src.speed:g}×"
