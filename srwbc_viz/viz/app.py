"""The browser GUI: a viser server showing the realtime simulation and sending it commands.

The GUI process never computes the simulation: the loop runs in its own process
(:class:`~srwbc_viz.sim.realtime.SimProcess`); here we read its telemetry and send commands. GUI
callbacks only send commands; :meth:`App.update` (≥ 30 Hz) reads the newest telemetry frame and
sets poses and widget values inside ``server.atomic()``.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import viser

from srwbc_viz.config import load_robot
from srwbc_viz.errors import SrwbcError
from srwbc_viz.model import RobotModel
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.realtime import STATUS_DIVERGED, STATUS_PAUSED, SimProcess
from srwbc_viz.sim.scenario import list_scenarios
from srwbc_viz.viz.scene import RobotScene, rotmat_to_wxyz

__all__ = ["App", "check_port_free"]

SCENE_HZ = 30.0
MIN_GAP = 0.005  # [s] at least this long between two scene updates (see App.run)
PANEL_HZ = 10.0
PLOT_HZ = 4.0
PLOT_WINDOW = 10.0  # [s]
PUSH_STIFFNESS = 300.0  # [N/m] spring of a push gizmo
PUSH_DAMPING = 30.0     # [N s/m]
FORCE_RANGE = 200.0     # [N] wrench sliders
TORQUE_RANGE = 50.0     # [N m]
TRANSITIONS = ("smooth", "hard", "dls")
EDIT_HOLD = 1.0         # [s] a widget a person just edited is not overwritten by the engine's value
GIZMO_MODES = ("push: drag to apply a spring force", "move targets", "off")
_THRESHOLD_RANGE = {"translation": (1.0, 100.0, 0.5), "platform_pose": (1.0, 100.0, 0.5),
                    "rotation": (0.05, 5.0, 0.05), "posture": (0.5, 50.0, 0.5)}
_THRESHOLD_UNIT = {"translation": "kg", "platform_pose": "kg | kg m²", "rotation": "kg m²", "posture": "kg | kg m²"}


def check_port_free(host: str, port: int) -> None:
    """Raise SrwbcError if ``host:port`` cannot be bound (viser would silently take port + 1)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise SrwbcError(f"cannot serve on http://{host}:{port}: {exc.strerror or exc} "
                             f"(is another app running? choose another --port)") from None


@dataclass
class _LevelWidgets:
    folder: object
    enabled: object
    threshold: object
    width: object
    bars: list
    info: object
    last_bars: np.ndarray = field(default_factory=lambda: np.zeros(0))


class App:
    """The viser application.

    Args:
        host, port: Where to serve (the default binds 127.0.0.1 only).
        scenario: Scenario to start with.
        sensing: "ideal" or "observer".
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, scenario: str = "free", sensing: str = "ideal"):
        check_port_free(host, port)
        self.sim = SimProcess(scenario, sensing=sensing)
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
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.position = (1.9, -1.7, 1.65)
        self.server.initial_camera.look_at = (0.25, 0.0, 0.95)
        self.server.scene.add_grid("/floor", width=8.0, height=8.0, cell_size=0.5, plane="xy")
        self.server.scene.add_light_hemisphere("/light/sky")
        self._edited: dict[int, float] = {}  # id(widget) -> when a person last edited it
        self._message = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._generation = -1
        self._robot_source = None
        self.scene: RobotScene | None = None
        self.levels: list[_LevelWidgets] = []
        self._dragging: set[str] = set()
        self._slider_wrench: dict[str, np.ndarray] = {}
        self._history: deque = deque(maxlen=int(PLOT_WINDOW * 100) + 10)
        self._since = 0
        self.scene_updates = 0  # frames drawn (the scene update rate, for benchmarks)
        self._last = {"panel": 0.0, "plot": 0.0}
        self._build_controls()
        self._rebuild()

    # ----------------------------------------------------------------------------- building
    def _build_controls(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False)
        tabs = gui.add_tab_group()
        self.tab_control = tabs.add_tab("Simulation")
        self.tab_tasks = tabs.add_tab("Tasks")
        self.tab_push = tabs.add_tab("Push")
        self.tab_plots = tabs.add_tab("Plots")
        with self.tab_control:
            self.status = gui.add_markdown("starting…")
            self.alert = gui.add_markdown("", visible=False)
            self.alert_reset = gui.add_button("Reset after divergence", color="red", visible=False)
            buttons = gui.add_button_group("Run", ("Pause", "Play", "Step", "Reset"))
            self.speed = gui.add_slider("Speed", min=0.1, max=2.0, step=0.05, initial_value=1.0)
            self.scenario = gui.add_dropdown("Scenario", tuple(list_scenarios()), initial_value=self._scenario_name())
            self.transition = gui.add_dropdown("Transition", TRANSITIONS, initial_value="smooth")
            self.nsc = gui.add_checkbox("Null-space compliance (30)", initial_value=False)
            self.gizmo_mode = gui.add_dropdown("Gizmos", GIZMO_MODES, initial_value=GIZMO_MODES[0])
            self.messages = gui.add_markdown("")
        with self.tab_push:
            gui.add_markdown("Drag a gizmo (Gizmos: push) to pull a point with a spring; "
                             "or set a constant wrench (world axes) at an interaction point:")
            self.wrench_point = gui.add_dropdown("Interaction point", ("right_tcp",), initial_value="right_tcp")
            self.wrench_sliders = [gui.add_slider(label, min=-FORCE_RANGE, max=FORCE_RANGE, step=1.0, initial_value=0.0)
                                   for label in ("Fx [N]", "Fy [N]", "Fz [N]")]
            self.wrench_sliders += [gui.add_slider(label, min=-TORQUE_RANGE, max=TORQUE_RANGE, step=0.5,
                                                   initial_value=0.0)
                                    for label in ("Tx [N m]", "Ty [N m]", "Tz [N m]")]
            self.wrench_clear = gui.add_button("Clear wrench")
            self.clear_all = gui.add_button("Clear all wrenches")
            self.push_link = gui.add_dropdown("Extra push gizmo at link", ("(none)",), initial_value="(none)")
        with self.tab_plots:
            empty = (np.zeros(2), np.zeros(2))
            self.plot_err = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "-"}), title="Task error norms",
                                          scales={"x": {"time": False}}, aspect=1.6)
            rate_series = ({"label": "t [s]"}, {"label": "‖dτ/dt‖ [N m/s]", "stroke": "#c0392b"})
            self.plot_rate = gui.add_uplot(empty, rate_series,
                                           title="‖dτ/dt‖ upper body", scales={"x": {"time": False}}, aspect=1.6)
            self.plot_act = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "-"}),
                                          title="Mean activation per level",
                                          scales={"x": {"time": False}, "y": {"auto": False, "range": (0.0, 1.05)}},
                                          aspect=1.6)

        @buttons.on_click
        def _(event) -> None:
            value = event.target.value
            self._send({"Pause": C.Pause(), "Play": C.Resume(), "Step": C.SingleStep(1), "Reset": C.Reset()}[value])

        @self.alert_reset.on_click
        def _(_event) -> None:
            self._send(C.Reset())
            self._send(C.Resume())

        self._on_client(self.speed, lambda v: C.SetSpeed(float(v)))
        self._on_client(self.scenario, lambda v: C.LoadScenario(v))
        self._on_client(self.transition, lambda v: C.SetTransition(v))
        self._on_client(self.nsc, lambda v: C.SetNullSpaceCompliance(bool(v)))

        @self.gizmo_mode.on_update
        def _(_event) -> None:
            self._update_gizmo_visibility()

        for slider in self.wrench_sliders:
            slider.on_update(self._on_wrench_slider)

        @self.wrench_point.on_update
        def _(event) -> None:
            if event.client is None:
                return
            values = self._slider_wrench.get(self.wrench_point.value, np.zeros(6))
            for slider, v in zip(self.wrench_sliders, values, strict=True):
                slider.value = float(v)  # a server-side assignment: the slider callback ignores it

        @self.wrench_clear.on_click
        def _(_event) -> None:
            link = self.wrench_point.value
            self._slider_wrench.pop(link, None)
            for slider in self.wrench_sliders:
                slider.value = 0.0
            self._send(C.ClearWrench(f"sliders:{link}"))

        @self.clear_all.on_click
        def _(_event) -> None:
            self._slider_wrench.clear()
            for slider in self.wrench_sliders:
                slider.value = 0.0
            self._send(C.ClearWrench(None))

        @self.push_link.on_update
        def _(_event) -> None:
            self._update_gizmo_visibility()

        @self.server.on_client_connect
        def _(_client) -> None:
            self._last["panel"] = 0.0  # refresh the status line soon

    def _scenario_name(self) -> str:
        name = str(self.sim.info.get("scenario", "free"))
        return name if name in list_scenarios() else list_scenarios()[0]

    def _on_client(self, handle, make_command) -> None:
        """Send a command when a *person* changes ``handle`` (not when the app syncs it: those events
        have no client). Async, so it runs on viser's event loop right after viser stored the
        person's value — a thread-pool callback could read ``handle.value`` only after
        :meth:`_update_panels` had reset it to the engine's older value, and drop the edit."""

        async def callback(event) -> None:
            if event.client is None:
                return
            self._edited[id(handle)] = time.monotonic()
            self._send(make_command(handle.value))

        handle.on_update(callback)

    def _sync(self, handle, value) -> None:
        """Show the engine's value in a widget, unless a person edited it in the last EDIT_HOLD
        seconds: their command is on its way, and resetting the widget to the engine's older value
        meanwhile would make it flicker back."""
        if time.monotonic() - self._edited.get(id(handle), -math.inf) >= EDIT_HOLD:
            handle.value = value

    def _send(self, cmd) -> None:
        self.sim.send(cmd)

    def _on_wrench_slider(self, event) -> None:
        if event.client is None:  # set by the app (clear, point switch), not by a person
            return
        link = self.wrench_point.value
        values = np.array([s.value for s in self.wrench_sliders], dtype=float)
        self._slider_wrench[link] = values
        if np.all(values == 0.0):
            self._send(C.ClearWrench(f"sliders:{link}"))
        else:
            self._send(C.ApplyWrench(f"sliders:{link}", link, tuple(values[:3]), tuple(values[3:])))

    def _rebuild(self) -> None:
        """(Re)create the scene and the task panels for the running scenario."""
        info = self.sim.info
        self._generation = info["generation"]
        if self.scene is None or info["robot"] != self._robot_source:
            if self.scene is not None:
                self.scene.remove()
                for gizmo in self._push_gizmos.values():
                    gizmo.remove()
                for gizmo in self._target_gizmos.values():
                    gizmo.remove()
            self.robot = RobotModel(load_robot(info["robot"]))
            self._robot_source = info["robot"]
            self.scene = RobotScene(self.server, self.robot, list(info["frames"]))
            self._push_gizmos: dict[str, object] = {}
            self._target_gizmos: dict[str, object] = {}
            links = list(self.robot.config.urdf_info.links)
            points = list(info["frames"]) + [link for link in links if link not in info["frames"]]
            self.wrench_point.options = tuple(points)
            self.wrench_point.value = points[min(1, len(points) - 1)]
            self.push_link.options = ("(none)",) + tuple(links)
            for f in info["frames"]:
                self._push_gizmos[f] = self._make_push_gizmo(f)
            self._push_gizmos["(extra)"] = self._make_push_gizmo(None)
            for f in info["frames"]:
                self._target_gizmos[f] = self._make_target_gizmo(f)
        for lw in self.levels:
            lw.folder.remove()
        self.levels = []
        with self.tab_tasks:
            for i, (name, kind) in enumerate(zip(info["tasks"], info["kinds"], strict=True)):
                self.levels.append(self._make_level(i, name, kind))
        self._history.clear()
        self._since = 0
        self._sync(self.scenario, self._scenario_name())
        self._update_gizmo_visibility()

    def _make_level(self, i: int, name: str, kind: str) -> _LevelWidgets:
        gui = self.server.gui
        frame = self.sim.latest()
        dim = int(np.diff(self._offsets())[i])
        folder = gui.add_folder(f"{i + 1}. {name}", expand_by_default=(i < 3))
        lo, hi, step = _THRESHOLD_RANGE[kind]
        value = float(frame["max_refl_setting"][i]) if frame is not None else lo
        hi = max(hi, value)
        lo = min(lo, value)
        with folder:
            gui.add_markdown(f"*{kind.replace('_', ' ')}, m = {dim}*")
            enabled = gui.add_checkbox("enabled", initial_value=frame is None or bool(frame["enabled"][i]))
            threshold = gui.add_slider(f"max reflected [{_THRESHOLD_UNIT[kind]}]", min=lo, max=hi, step=step,
                                       initial_value=value)
            ratio = float(frame["width_ratio"][i]) if frame is not None else 0.4
            width = gui.add_slider("activation width h/δ", min=0.05, max=0.95, step=0.05, initial_value=ratio)
            bars = [gui.add_progress_bar(100.0, color="teal") for _ in range(dim)]
            info = gui.add_markdown("")
        self._on_client(enabled, lambda v, name=name: C.SetEnabled(name, bool(v)))
        self._on_client(threshold, lambda v, name=name: C.SetThreshold(name, float(v)))
        self._on_client(width, lambda v, name=name: C.SetActivationWidth(name, float(v)))
        return _LevelWidgets(folder, enabled, threshold, width, bars, info, np.full(dim, 100.0))

    def _offsets(self) -> np.ndarray:
        return np.asarray(self.sim.info["offsets"])

    # ------------------------------------------------------------------------------ gizmos
    def _make_push_gizmo(self, frame: str | None):
        name = frame or "extra"
        gizmo = self.server.scene.add_transform_controls(f"/push/{name}", scale=0.18, disable_rotations=True,
                                                         depth_test=False, line_width=3.0)
        wrench_id = f"drag:{name}"

        @gizmo.on_update
        def _(event) -> None:
            link = frame if frame is not None else self.push_link.value
            if link == "(none)":
                return
            if event.phase == "end":
                self._dragging.discard(wrench_id)
                self._send(C.ClearWrench(wrench_id))
                return
            self._dragging.add(wrench_id)
            self._send(C.SpringWrench(wrench_id, link, target=tuple(float(x) for x in gizmo.position),
                                      stiffness=PUSH_STIFFNESS, damping=PUSH_DAMPING))

        return gizmo

    def _make_target_gizmo(self, frame: str):
        gizmo = self.server.scene.add_transform_controls(f"/target_gizmo/{frame}", scale=0.2, depth_test=False)
        tasks = [(n, k) for n, k in zip(self.sim.info["tasks"], self.sim.info["kinds"], strict=True)]
        key = f"target:{frame}"

        @gizmo.on_update
        def _(event) -> None:
            if event.phase == "end":
                self._dragging.discard(key)
                return
            self._dragging.add(key)
            for name, kind in tasks:
                if self._task_frame(name) != frame:
                    continue
                if kind == "translation":
                    self._send(C.SetTarget(name, tuple(float(x) for x in gizmo.position)))
                elif kind == "rotation":
                    self._send(C.SetTarget(name, tuple(float(x) for x in gizmo.wxyz)))
                elif kind == "platform_pose":
                    w, x, y, z = gizmo.wxyz
                    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
                    p = gizmo.position
                    self._send(C.SetTarget(name, (float(p[0]), float(p[1]), yaw)))

        return gizmo

    def _task_frame(self, task: str) -> str | None:
        info = self.sim.info
        return info["task_frames"][info["tasks"].index(task)] if task in info["tasks"] else None

    def _update_gizmo_visibility(self) -> None:
        mode = self.gizmo_mode.value
        for name, gizmo in self._push_gizmos.items():
            gizmo.visible = mode == GIZMO_MODES[0] and (name != "(extra)" or self.push_link.value != "(none)")
        for gizmo in self._target_gizmos.values():
            gizmo.visible = mode == GIZMO_MODES[1]

    # ------------------------------------------------------------------------------ updating
    def update(self) -> None:
        """Read the newest telemetry and refresh the scene (and, less often, panels and plots)."""
        acks = self.sim.poll()
        for _text, ok, reason in acks:
            if not ok:
                self._message = f"rejected: {reason}"
        if not self.sim.alive:
            self.status.content = f"**{self.sim.death_message()}** — restart the app"
            return
        if self.sim.info.get("generation") != self._generation:
            with self.server.atomic():
                self._rebuild()
        frames, self._since = self.sim.telemetry.since(self._since)
        for f in frames:
            self._history.append((f["t"], f["err_norm"].copy(), f["tau_rate"], f["act_mean"].copy()))
        frame = frames[-1] if frames else self.sim.latest()
        if frame is None:
            return
        now = time.time()
        self.scene_updates += 1
        with self.server.atomic():
            self.scene.update(frame)
            self._follow_gizmos(frame)
            if now - self._last["panel"] >= 1.0 / PANEL_HZ:
                self._last["panel"] = now
                self._update_panels(frame)
            if now - self._last["plot"] >= 1.0 / PLOT_HZ and len(self._history) > 2:
                self._last["plot"] = now
                self._update_plots()

    def _follow_gizmos(self, frame: np.ndarray) -> None:
        frames = list(self.sim.info["frames"])
        for k, f in enumerate(frames):
            push = self._push_gizmos.get(f)
            if push is not None and f"drag:{f}" not in self._dragging:
                push.position = frame["frame_pos"][k]
            target = self._target_gizmos.get(f)
            if target is not None and f"target:{f}" not in self._dragging:
                target.position = frame["target_pos"][k]
                target.wxyz = rotmat_to_wxyz(frame["target_rot"][k])
        extra = self._push_gizmos.get("(extra)")
        link = self.push_link.value
        if extra is not None and link != "(none)" and "drag:extra" not in self._dragging:
            import pinocchio as pin

            fid = self.robot.pin_model.getFrameId(link)
            pin.updateFramePlacement(self.robot.pin_model, self.scene.data, fid)
            extra.position = self.scene.data.oMf[fid].translation

    def _update_panels(self, frame: np.ndarray) -> None:
        status = int(frame["status"])
        state = {STATUS_PAUSED: "paused", STATUS_DIVERGED: "diverged"}.get(status, "running")
        clients = len(self.server.get_clients())
        self.status.content = (
            f"**{state}** · t = {frame['t']:.2f} s · realtime factor {frame['rtf']:.2f} · "
            f"controller {frame['ctrl_us']:.0f} µs/step · tick p99 {frame['tick_p99_us']:.0f} µs · "
            f"lag events {int(frame['lag_events'])} · clients {clients}")
        message = frame["message"].decode()
        self.alert.content = f"⚠️ **The simulation paused itself** — {message}" if message else ""
        self.alert.visible = bool(message)
        self.alert_reset.visible = status == STATUS_DIVERGED
        self.messages.content = self._message
        self._sync(self.transition, TRANSITIONS[int(frame["transition"])])
        self._sync(self.nsc, bool(frame["nsc"]))
        self._sync(self.speed, float(round(frame["speed"] / 0.05) * 0.05))
        off = self._offsets()
        for i, lw in enumerate(self.levels):
            s = slice(off[i], off[i + 1])
            self._sync(lw.enabled, bool(frame["enabled"][i]))
            setting = float(frame["max_refl_setting"][i])
            if lw.threshold.min <= setting <= lw.threshold.max:
                self._sync(lw.threshold, setting)
            self._sync(lw.width, float(round(frame["width_ratio"][i] / 0.05) * 0.05))
            act = frame["act"][s] * 100.0
            for k in np.flatnonzero(np.abs(act - lw.last_bars) > 0.5):
                lw.bars[k].value = float(act[k])
            lw.last_bars = act.copy()
            sigma = frame["sigma"][s]
            rank = int(frame["rank"][i])
            refl = frame["refl_max"][i]
            refl_text = "∞" if refl >= 1e29 else f"{refl:.3g}"
            lw.info.content = (
                f"σ = {' '.join(f'{v:.3g}' for v in sigma[:rank])} · δ = {frame['delta'][i]:.3g} · "
                f"rank {rank}/{len(sigma)}  \n"
                f"largest reflected {refl_text} vs limit {frame['refl_limit'][i]:.3g} · "
                f"‖x̃‖ = {frame['err_norm'][i]:.3g}")

    def _update_plots(self) -> None:
        hist = list(self._history)
        t = np.array([h[0] for h in hist])
        keep = t >= t[-1] - PLOT_WINDOW
        stride = max(1, int(keep.sum() // 400))
        idx = np.flatnonzero(keep)[::stride]
        t = t[idx]
        err = np.array([hist[k][1] for k in idx])
        rate = np.array([hist[k][2] for k in idx])
        act = np.array([hist[k][3] for k in idx])
        names = self.sim.info["tasks"]
        palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]
        series = ({"label": "t [s]"},) + tuple({"label": n, "stroke": palette[k % len(palette)]}
                                               for k, n in enumerate(names))
        self.plot_err.series = series
        self.plot_err.data = (t,) + tuple(err[:, k] for k in range(err.shape[1]))
        self.plot_rate.data = (t, rate)
        self.plot_act.series = series
        self.plot_act.data = (t,) + tuple(act[:, k] for k in range(act.shape[1]))

    # ------------------------------------------------------------------------------ running
    def run(self) -> None:
        """Update until :meth:`stop` (or Ctrl-C)."""
        period = 1.0 / SCENE_HZ
        due = time.perf_counter()
        while not self._stop.is_set():
            try:
                self.update()
            except SrwbcError as exc:
                self._message = str(exc)
            # Fixed-rate deadlines (the wait's overshoot does not accumulate). viser sends nothing
            # while any thread is inside server.atomic(), so after an update that overran its slot
            # the loop still pauses MIN_GAP: the callbacks' messages (a widget reset by "Clear
            # wrench", say) go out between updates instead of waiting for a quiet moment.
            due += period
            now = time.perf_counter()
            if due < now + MIN_GAP:
                due = now + MIN_GAP
            self._stop.wait(due - now)

    def start(self) -> App:
        """Run the update loop in a background thread (for tests and notebooks)."""
        self._thread = threading.Thread(target=self.run, name="srwbc-gui-update", daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        """Ask :meth:`run` to return (safe from a signal handler)."""
        self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.server.stop()
        self.sim.close()
