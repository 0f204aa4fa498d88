"""The browser GUI: a viser server showing the realtime simulation and sending it commands.

The GUI process never computes the simulation: the loop runs in its own process, supervised
(:class:`~srwbc_viz.sim.supervisor.Supervisor`: restarted in the state it last published when it dies);
here we read its telemetry and send commands. The page
is made of small parts over the same server and telemetry frame: the 3D scene (:mod:`.scene`), the
panels (:mod:`.panels`), the gizmos (:mod:`.gizmos`) and the plots (:mod:`.plots`). Their callbacks only
send commands; :meth:`App.update` (≥ 30 Hz) reads the newest frame and sets poses and widget values
inside ``server.atomic()``.

One thread touches viser: its event loop's. viser 1.1.1 is not safe to drive from another thread: its
message buffer (``viser/infra/_async_message_buffer.py``, ``AsyncMessageBuffer.push``) calls
``asyncio.Event.set()`` directly in the thread that sets a handle property (besides scheduling the same
call with ``call_soon_threadsafe``). ``asyncio.Event`` is not thread-safe: ``set()`` iterates the event's
deque of waiters while, on the loop's thread, each client's message producer adds itself to that deque
(``await message_event.wait()``). With the update in a thread of its own and 20 clients connected, that
raised ``RuntimeError: deque mutated during iteration`` in the update thread within a minute and ended the
server (issue 12). So :meth:`App.update` runs as a task on viser's event loop, every callback is ``async``
(viser awaits those on its loop; plain functions would run in its thread pool), the widgets are built on
the loop too, and other threads (tests, notebooks) go through :meth:`App.call`. Every part of an update and
every callback runs under a :class:`~srwbc_viz.viz.faults.FaultLog`: a failure is logged once, counted and
shown, and the server keeps serving. Only Ctrl-C or SIGTERM end it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import viser

from srwbc_viz.config import load_robot
from srwbc_viz.robot.model import RobotModel
from srwbc_viz.scenario import list_scenarios
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.supervisor import Supervisor
from srwbc_viz.sim.telemetry import GHOST_OFF
from srwbc_viz.viz.edits import EditGuard
from srwbc_viz.viz.ellipsoids import SCALE_NOTE, ReflectedMassEllipsoids, drawn_levels
from srwbc_viz.viz.faults import FaultLog
from srwbc_viz.viz.gizmos import PUSH_STIFFNESS, Gizmos
from srwbc_viz.viz.health import HealthFile
from srwbc_viz.viz.limits_panel import LIMITS_HZ, LimitsPanel
from srwbc_viz.viz.panels import ControlPanel, TaskPanels
from srwbc_viz.viz.plots import Plots
from srwbc_viz.viz.push import PushPanel
from srwbc_viz.viz.readouts import Readouts
from srwbc_viz.viz.remote import CommandEndpoint
from srwbc_viz.viz.scene import RobotBody, RobotScene, frame_camera
from srwbc_viz.viz.serving import check_port_free, drop_stalled, exposure_warning, is_loopback
from srwbc_viz.viz.timeline import RECORD_DIR, ReplaySource, SessionRecorder, TimelinePanel
from srwbc_viz.viz.view import ViewPanel
from srwbc_viz.viz.world_view import WorldView, scenario_objects

__all__ = ["PUSH_STIFFNESS", "App", "check_port_free", "exposure_warning", "is_loopback"]

SCENE_HZ = 30.0
MIN_GAP = 0.005  # [s] at least this long between two updates: the event loop serves the callbacks and sends
# the messages in between
CALL_TIMEOUT = 30.0  # [s] App.call waits this long for the event loop
PANEL_HZ = 10.0
PLOT_HZ = 4.0
GHOST_TINT, GHOST_OPACITY = (255, 140, 50), 0.35


class App:
    """The viser application.

    Args:
        host, port: Where to serve (the default binds 127.0.0.1 only).
        scenario: Scenario to start with.
        sensing: "ideal" or "observer".
        record_dir: Where the Record button writes recordings.
        replay: A recording's file to show with a timeline instead of a live simulation.
        health: Where to write the server's health for programs (:mod:`.health`; default: the environment's
            ``SRWBC_HEALTH``, else nowhere).

    Attributes:
        server, sim: The viser server and the (supervised) loop process (in a replay: the ReplaySource).
        controls, tasks, limits, push, view, plots: The panels. scene, gizmos: The 3D scene and the gizmos of the
            session. ellipsoids, ghost: The reflected-mass ellipsoids and the ghost robot's body.
        recorder: The Record button's recorder (None in a replay). timeline: The replay's panel (or None).
        faults: What failed in updates and callbacks (counted, logged once, shown in the status line).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        scenario: str = "free",
        sensing: str = "ideal",
        record_dir: str | Path = RECORD_DIR,
        replay: str | Path | None = None,
        health: str | Path | None = None,
        api_port: int | None = None,
    ):
        check_port_free(host, port)
        if api_port is not None and replay is None:
            check_port_free("127.0.0.1", api_port)
        self.replay_path = str(replay) if replay is not None else None
        if replay is not None:
            from srwbc_viz.sim.recording import Recording

            recording = Recording.load(replay)
            for note in recording.notes:
                print(f"srwbc-viz: {note}", flush=True)
            self.sim = ReplaySource(recording)
        else:
            self.sim = Supervisor(scenario, sensing=sensing)
        self.record_dir = Path(record_dir)
        try:
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        except BaseException:
            self.sim.close()
            raise
        actual = self.server.get_port()
        self.host, self.port = host, actual
        if actual != port:  # lost a race for the port: say where we really are
            print(f"srwbc-viz: port {port} was taken; serving on port {actual}")
        self.url = f"http://{host}:{actual}"
        self.exposure = exposure_warning(host, actual)  # "" on loopback
        self.faults = FaultLog()
        self.health = HealthFile(health)
        self._message = ""
        self._stop = threading.Event()
        self._task: concurrent.futures.Future | None = None
        self._loop = self.server.get_event_loop()
        self._loop_thread = self._run_on_loop(threading.get_ident)
        self._generation = -1
        self._session: str | None = None
        self._senders: dict[int, int] = {}  # request id -> id of the client whose input it was
        self.refusals: deque[str] = deque(maxlen=100)  # the reasons shown for refused input, newest last
        self._robot_source = None
        self._anchors: tuple[str, ...] | None = None
        self.scene: RobotScene | None = None
        self.world_view: WorldView | None = None
        self._world_for: str | None = None
        self.ghost: RobotBody | None = None
        self.ellipsoids: ReflectedMassEllipsoids | None = None
        self.recorder: SessionRecorder | None = None
        self.timeline: TimelinePanel | None = None
        self._plots_for = None
        self.gizmos: Gizmos | None = None
        self.tasks: TaskPanels | None = None
        self._hierarchy = None
        self._since = 0
        self._stalls: dict[int, tuple[int, float]] = {}  # client id -> (unsent bytes, since when)
        self.scene_updates = 0  # frames drawn (the scene update rate, for benchmarks)
        self.update_rate = 0.0  # [1/s] of those, over the last second
        self._rate = (0, time.time())
        self._last = {"panel": 0.0, "plot": 0.0, "limits": 0.0}
        self.remote: CommandEndpoint | None = None  # scripts' commands (viz/remote.py), with api_port
        try:
            self.call(self._build)
            if api_port is not None and replay is None:
                self.remote = CommandEndpoint(self, api_port)
        except BaseException:
            self.server.stop()
            self.sim.close()
            raise

    # ----------------------------------------------------------------------------- threads
    def _run_on_loop(self, fn: Callable[..., Any], *args) -> Any:
        future: concurrent.futures.Future = concurrent.futures.Future()

        def run() -> None:
            try:
                future.set_result(fn(*args))
            except BaseException as exc:
                future.set_exception(exc)

        self._loop.call_soon_threadsafe(run)
        return future.result(timeout=CALL_TIMEOUT)

    def call(self, fn: Callable[..., Any], *args) -> Any:
        """``fn(*args)`` on viser's event loop (the one thread that may touch viser's handles, see the
        module's docstring); returns its result. From the loop's own thread, a plain call."""
        if threading.get_ident() == self._loop_thread:
            return fn(*args)
        return self._run_on_loop(fn, *args)

    # ----------------------------------------------------------------------------- building
    def _build(self) -> None:
        server = self.server
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/floor", width=8.0, height=8.0, cell_size=0.5, plane="xy")
        server.scene.add_light_hemisphere("/light/sky")
        self.world_view = WorldView(server)
        server.gui.configure_theme(control_width="large", dark_mode=False)
        tabs = server.gui.add_tab_group()
        replay = isinstance(self.sim, ReplaySource)
        self.tab_control = tabs.add_tab("Simulation")
        self.tab_replay = tabs.add_tab("Replay") if replay else None
        self.tab_tasks = tabs.add_tab("Tasks")
        self.tab_limits = tabs.add_tab("Limits")
        self.tab_push = tabs.add_tab("Push")
        self.tab_view = tabs.add_tab("View")
        self.tab_plots = tabs.add_tab("Plots")
        self.tab_values = tabs.add_tab("Values")
        self.guard = EditGuard(self._send, self.faults, self.reject)
        if replay:
            self.timeline = TimelinePanel(server, self.tab_replay, self.guard, self.sim, self.replay_path or "")
        else:
            self.recorder = SessionRecorder(self.sim, self.record_dir)
        self.view = ViewPanel(server, self.tab_view, self.guard, SCALE_NOTE, self._record, live=not replay)
        self.view.on_levels = self._ellipsoid_visibility
        self._scenarios = self._scenario_choices()
        self.controls = ControlPanel(
            server,
            self.tab_control,
            self.guard,
            tuple(self._scenarios),
            self._scenario_name(),
            lambda label: self._scenarios.get(label, label),
            self.exposure,
        )
        self.push = PushPanel(server, self.tab_push, self.guard)
        self.plots = Plots(server, self.tab_plots)
        self.readouts = Readouts(server, self.tab_values)
        self.limits = LimitsPanel(server, self.tab_limits)
        self.guard.listen(
            self.controls.gizmo_mode.on_update, lambda _event: self._update_gizmo_visibility(), "gizmo mode"
        )
        self.guard.listen(
            self.push.extra_link.on_update, lambda _event: self._update_gizmo_visibility(), "extra gizmo link"
        )

        def client_connected(_client) -> None:
            self._last["panel"] = 0.0  # refresh the status line soon

        def client_disconnected(client) -> None:
            if self.gizmos is not None:
                self.gizmos.drop_client(client.client_id)

        server.on_client_connect(self.faults.callback("client connect", client_connected))
        server.on_client_disconnect(self.faults.callback("client disconnect", client_disconnected))
        self._rebuild()

    # ----------------------------------------------------------------------------- building
    def _scenario_choices(self) -> dict[str, str]:
        """The scenario picker: label → what LoadScenario gets. The shipped scenarios for the default robot;
        for another robot, the scenario files next to the one started that use the same robot (the robot is
        never swapped behind the user's back)."""
        info = self.sim.info
        shipped = list_scenarios(robot=info.robot)
        if info.scenario in list_scenarios():
            return {name: name for name in shipped}
        start = Path(info.scenario_file)
        choices = {Path(p).stem: p for p in list_scenarios(start.parent, robot=info.robot)}
        if str(start) not in choices.values():  # started from a robot file: free play with its default hierarchy
            choices[f"free ({start.name})"] = str(start)
        return choices

    def _scenario_name(self) -> str:
        info = self.sim.info
        for label, value in self._scenarios.items():
            if value == info.scenario or Path(value).resolve() == Path(info.scenario_file).resolve():
                return label
        return next(iter(self._scenarios), str(info.scenario))

    @property
    def session(self) -> str | None:
        """The session the page shows (commands are sent for it)."""
        return self._session

    def _send(self, cmd: C.Command, client=None) -> int | None:
        """Send a command of the page (for the session it was built for); if it is rejected, here or by the
        loop, the page says why (and ``client``, the page that sent it, gets a notification)."""
        try:
            request_id = self.sim.send(cmd, session=self._session)
        except C.CommandError as exc:
            self.reject(str(exc), client)
            return None
        if client is not None:
            self._senders[request_id] = client.client_id
            while len(self._senders) > 200:
                self._senders.pop(next(iter(self._senders)))
        return request_id

    def reject(self, reason: str, client=None) -> None:
        """Show on the page why a command was not applied: under the controls for everyone, and as a
        notification to ``client`` (the page whose input it was; a viser ClientHandle), where it looks."""
        self.refusals.append(reason)
        self._message = f"rejected ({time.strftime('%H:%M:%S')}): {reason}"
        self._last["panel"] = 0.0  # show it at the next update
        if client is not None:
            client.add_notification("Not applied", reason, color="red", auto_close_seconds=8.0)

    def _rebuild(self) -> None:
        """(Re)create the scene, gizmos and task panels for the running session."""
        info = self.sim.info
        self._generation = info.generation
        self._session = info.session
        if self.scene is None or info.robot != self._robot_source or info.anchors != self._anchors:
            if self.scene is not None:
                self.scene.remove()
                self.gizmos.remove()
                self.ghost.remove()
            self.robot = RobotModel(load_robot(info.robot))
            self._robot_source, self._anchors = info.robot, info.anchors
            self.scene = RobotScene(self.server, self.robot, list(info.anchors))
            self.ghost = RobotBody(self.server, self.robot, "/ghost", tint=GHOST_TINT, opacity=GHOST_OPACITY)
            self.ghost.visible = False
            frame_camera(self.server, self.robot, self.scene.visuals)
            links = list(self.robot.config.description.links)
            self.gizmos = Gizmos(self.server, info, self.scene, links, self.guard)
            points = [a for a in info.anchors if a in links] + [link for link in links if link not in info.anchors]
            self.push.set_points(points, links)
        hierarchy = (info.tasks, info.offsets)
        if self.tasks is None or hierarchy != self._hierarchy:  # (a restart or a reload keeps the same panels)
            if self.tasks is not None:
                self.tasks.remove()
                self.ellipsoids.remove()
            self.tasks = TaskPanels(self.server, self.tab_tasks, self.guard, info, self.sim.telemetry.latest())
            levels = drawn_levels(info)
            self.ellipsoids = ReflectedMassEllipsoids(self.server, levels)
            self.view.set_levels([level.name for level in levels])
            self._ellipsoid_visibility()
            self._hierarchy = hierarchy
        self.limits.reset(info, self.robot.pin_model)
        if (info.tasks, info.offsets, info.scenario) != self._plots_for:
            self.plots.reset(info)
            self.readouts.reset(info)
            self._plots_for = (info.tasks, info.offsets, info.scenario)
        else:  # the same session's kind (a restarted loop, a replay's seek): the same plots, no old samples
            self.plots.clear()
        self._since = 0
        self.guard.sync(self.controls.scenario, self._scenario_name())
        self._update_gizmo_visibility()
        if info.scenario_file != self._world_for:  # the scenario's objects (last: a bad file spoils nothing else)
            self._world_for = info.scenario_file
            self.world_view.set_objects(scenario_objects(info.scenario_file))

    def _update_gizmo_visibility(self) -> None:
        if self.gizmos is not None:
            self.gizmos.set_visibility(self.controls.mode, self.push.extra_link.value)

    # ------------------------------------------------------------------------------ updating
    def update(self) -> None:
        """Read the newest telemetry and refresh the scene (and, less often, panels and plots).

        Runs on viser's event loop (:meth:`call` it from elsewhere). Each part runs under the fault log: one
        that fails is recorded and the others still run.
        """
        run = self.faults.run
        acks = run("supervision", self.sim.poll) or []
        for ack in acks:
            sender = self._senders.pop(ack.request_id, None)
            if not ack.ok:
                self.reject(ack.reason, self.server.get_clients().get(sender) if sender is not None else None)
        if self.remote is not None and acks:
            self.remote.answered(acks)
        if self.sim.telemetry is None:  # the loop process died: restarting, or stopped
            run("status", self._show_outage)
            run("health", self.health.write, self, None)
            return
        if self.sim.info.session != self._session:
            with self.server.atomic():
                run("rebuild", self._rebuild)
        got = run("telemetry", self.sim.telemetry.since, self._since)
        if got is None:
            return
        frames, self._since = got
        run("plots", self.plots.add, frames)
        if self.recorder is not None:
            run("recorder", self.recorder.add, frames, self._session)
            run("recording", self.recorder.poll)
            if self.view.recording and not self.recorder.recording:  # it stopped by itself (the session ended)
                self.view.recording_stopped()
        frame = frames[-1] if frames else self.sim.telemetry.latest()
        if frame is None:
            return
        now = time.time()
        self.scene_updates += 1
        if now - self._rate[1] >= 1.0:
            self.update_rate = (self.scene_updates - self._rate[0]) / (now - self._rate[1])
            self._rate = (self.scene_updates, now)
        run("health", self.health.write, self, frame)
        with self.server.atomic():
            run("scene", self.scene.update, frame)
            run("world", self.world_view.update, frame, bool(self.view.contacts.value))
            run("ellipsoids", self.ellipsoids.update, frame, self.sim.info.offsets)
            run("ghost", self._show_ghost, frame)
            run("collision lines", self.limits.update_scene, frame)
            run("gizmos", self.gizmos.follow, frame)
            if now - self._last["panel"] >= 1.0 / PANEL_HZ:
                self._last["panel"] = now
                run("stalled clients", self._drop_stalled_clients)
                run("drags", self.gizmos.drop_orphans, set(self.server.get_clients()))
                run("controls", self.controls.show, frame, self._notices(), self._status_extra())
                run("tasks", self.tasks.show, frame)
                run("values", self.readouts.show, frame)
                if now - self._last["limits"] >= 1.0 / LIMITS_HZ:
                    self._last["limits"] = now
                    run("limits", self.limits.show, frame)
                run("view", self.view.show, frame, self.recorder.status if self.recorder is not None else "")
                if self.timeline is not None:
                    run("timeline", self.timeline.show)
            if now - self._last["plot"] >= 1.0 / PLOT_HZ and self.plots.ready:
                self._last["plot"] = now
                run("plots", self.plots.show)

    def _show_ghost(self, frame: np.ndarray) -> None:
        on = int(frame["ghost"]) != GHOST_OFF
        self.ghost.visible = on
        if on:
            self.ghost.pose(frame["ghost_q"], (0.0, -float(self.view.ghost_offset.value), 0.0))

    def _ellipsoid_visibility(self) -> None:
        if self.ellipsoids is not None:
            self.ellipsoids.shown = bool(self.view.ellipsoids.value)
            visible = self.view.visible_levels()
            if len(visible) == len(self.ellipsoids.levels):
                self.ellipsoids.visible = visible

    def _record(self, on: bool) -> None:
        """The Record button: start keeping frames, or stop and save (the file is written when the loop's
        log comes, see :class:`~srwbc_viz.viz.timeline.SessionRecorder`)."""
        if self.recorder is None:
            return
        if on:
            self.recorder.start()
        else:
            self.recorder.stop()

    def _drop_stalled_clients(self) -> None:
        """Close the connections that stopped taking data (see :func:`~srwbc_viz.viz.serving.drop_stalled`)."""
        self._stalls = drop_stalled(self.server, self._stalls, self.gizmos)

    def _notices(self) -> str:
        """The messages under the controls: the last restart, the last rejection, the last GUI failure."""
        return "  \n".join(text for text in (self.sim.notice, self._message, self.faults.summary()) if text)

    def _status_extra(self) -> str:
        """The end of the status line: the GUI's update rate, and what went wrong so far, if anything."""
        extra = f" · GUI {self.update_rate:.0f} updates/s"
        main, ghost = self.plots.max_tau_rate()
        extra += f" · max ‖dτ/dt‖ (10 s) {main:.4g} N m/s" + (f", ghost {ghost:.4g} N m/s" if ghost is not None else "")
        extra += f" · restarts {self.sim.restarts}" if self.sim.restarts else ""
        return extra + (f" · GUI errors {self.faults.count}" if self.faults.count else "")

    def _show_outage(self) -> None:
        """No loop process runs: say why, and (when the supervisor gave up) offer a Reset."""
        now = time.time()
        if now - self._last["panel"] >= 1.0 / PANEL_HZ:
            self._last["panel"] = now
            self.controls.show_outage(self.sim.state, self.sim.notice, self._notices())

    # ------------------------------------------------------------------------------ running
    async def _update_forever(self) -> None:
        """:meth:`update` at SCENE_HZ on viser's event loop until :meth:`stop`."""
        period = 1.0 / SCENE_HZ
        due = time.perf_counter()
        while not self._stop.is_set():
            try:
                self.update()
            except Exception as exc:  # (update guards its parts; this is for a bug between them)
                self.faults.record("update", exc)
            # Fixed-rate deadlines (the wait's overshoot does not accumulate); after an update that
            # overran its slot the loop still yields MIN_GAP to the callbacks and the message producers.
            due += period
            now = time.perf_counter()
            if due < now + MIN_GAP:
                due = now + MIN_GAP
            await asyncio.sleep(due - now)

    def start(self) -> App:
        """Start updating (on viser's event loop) and return at once (for tests and notebooks)."""
        if self._task is None:
            self._task = asyncio.run_coroutine_threadsafe(self._update_forever(), self._loop)
        return self

    def run(self) -> None:
        """Update until :meth:`request_stop` (or Ctrl-C, raised here)."""
        self.start()
        while not self._stop.wait(0.25):
            pass

    def request_stop(self) -> None:
        """Ask :meth:`run` to return (safe from a signal handler)."""
        self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._task is not None:
            try:
                self._task.result(timeout=5)
            except (concurrent.futures.TimeoutError, concurrent.futures.CancelledError):
                self._task.cancel()
        if self.remote is not None:
            self.remote.close()
        self.server.stop()
        self.sim.close()
