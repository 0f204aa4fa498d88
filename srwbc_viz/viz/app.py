"""The browser GUI: a viser server showing the realtime simulation and sending it commands.

The GUI process never computes the simulation: the loop runs in its own process
(:class:`~srwbc_viz.sim.process.SimProcess`); here we read its telemetry and send commands. The page
is made of small parts over the same server and telemetry frame: the 3D scene (:mod:`.scene`), the
panels (:mod:`.panels`), the gizmos (:mod:`.gizmos`) and the plots (:mod:`.plots`). Their callbacks only
send commands; :meth:`App.update` (≥ 30 Hz) reads the newest frame and sets poses and widget values
inside ``server.atomic()``.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import numpy as np
import viser

from srwbc_viz.config import load_robot
from srwbc_viz.errors import SrwbcError
from srwbc_viz.model import RobotModel
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.process import SimProcess
from srwbc_viz.sim.scenario import list_scenarios
from srwbc_viz.viz.gizmos import PUSH_STIFFNESS, Gizmos
from srwbc_viz.viz.panels import ControlPanel, EditGuard, PushPanel, TaskPanels
from srwbc_viz.viz.plots import Plots
from srwbc_viz.viz.scene import RobotScene

__all__ = ["PUSH_STIFFNESS", "App", "check_port_free"]

SCENE_HZ = 30.0
MIN_GAP = 0.005  # [s] at least this long between two scene updates (see App.run)
PANEL_HZ = 10.0
PLOT_HZ = 4.0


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


class App:
    """The viser application.

    Args:
        host, port: Where to serve (the default binds 127.0.0.1 only).
        scenario: Scenario to start with.
        sensing: "ideal" or "observer".

    Attributes:
        server, sim: The viser server and the loop process.
        controls, tasks, push, plots: The panels. scene, gizmos: The 3D scene and the gizmos of the session.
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
        server = self.server
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/floor", width=8.0, height=8.0, cell_size=0.5, plane="xy")
        server.scene.add_light_hemisphere("/light/sky")
        self._message = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._generation = -1
        self._robot_source = None
        self._anchors: tuple[str, ...] | None = None
        self.scene: RobotScene | None = None
        self.gizmos: Gizmos | None = None
        self.tasks: TaskPanels | None = None
        self._since = 0
        self.scene_updates = 0  # frames drawn (the scene update rate, for benchmarks)
        self._last = {"panel": 0.0, "plot": 0.0}

        server.gui.configure_theme(control_width="large", dark_mode=False)
        tabs = server.gui.add_tab_group()
        self.tab_control = tabs.add_tab("Simulation")
        self.tab_tasks = tabs.add_tab("Tasks")
        self.tab_push = tabs.add_tab("Push")
        self.tab_plots = tabs.add_tab("Plots")
        self.guard = EditGuard(self._send)
        self._scenarios = self._scenario_choices()
        self.controls = ControlPanel(server, self.tab_control, self.guard, tuple(self._scenarios),
                                     self._scenario_name(), lambda label: self._scenarios.get(label, label))
        self.push = PushPanel(server, self.tab_push, self._send)
        self.plots = Plots(server, self.tab_plots)

        @self.controls.gizmo_mode.on_update
        def _(_event) -> None:
            self._update_gizmo_visibility()

        @self.push.extra_link.on_update
        def _(_event) -> None:
            self._update_gizmo_visibility()

        @server.on_client_connect
        def _(_client) -> None:
            self._last["panel"] = 0.0  # refresh the status line soon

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

    def _frame_camera(self) -> None:
        """Point the initial camera at the robot: its bounding box at home, from the front right, above."""
        lo, hi = self.robot.bounding_box(visuals=self.scene.visuals)
        center = (lo + hi) / 2.0
        radius = max(0.25, float(np.linalg.norm(hi - lo)) / 2.0)
        direction = np.array([0.668, -0.688, 0.283])
        right = np.cross(-direction, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        target = center + 0.35 * radius * right  # the robot left of the middle: the panel covers the right
        self.server.initial_camera.look_at = tuple(target)
        self.server.initial_camera.position = tuple(target + 2.4 * radius * direction)

    def _send(self, cmd: C.Command) -> int:
        return self.sim.send(cmd)

    def _rebuild(self) -> None:
        """(Re)create the scene, gizmos and task panels for the running session."""
        info = self.sim.info
        self._generation = info.generation
        if self.scene is None or info.robot != self._robot_source or info.anchors != self._anchors:
            if self.scene is not None:
                self.scene.remove()
                self.gizmos.remove()
            self.robot = RobotModel(load_robot(info.robot))
            self._robot_source, self._anchors = info.robot, info.anchors
            self.scene = RobotScene(self.server, self.robot, list(info.anchors))
            self._frame_camera()
            links = list(self.robot.config.description.links)
            self.gizmos = Gizmos(self.server, info, self.scene, links, self._send)
            points = [a for a in info.anchors if a in links] + [link for link in links if link not in info.anchors]
            self.push.set_points(points, links)
        if self.tasks is not None:
            self.tasks.remove()
        self.tasks = TaskPanels(self.server, self.tab_tasks, self.guard, info, self.sim.telemetry.latest())
        self.plots.reset(info)
        self._since = 0
        self.guard.sync(self.controls.scenario, self._scenario_name())
        self._update_gizmo_visibility()

    def _update_gizmo_visibility(self) -> None:
        if self.gizmos is not None:
            self.gizmos.set_visibility(self.controls.mode, self.push.extra_link.value)

    # ------------------------------------------------------------------------------ updating
    def update(self) -> None:
        """Read the newest telemetry and refresh the scene (and, less often, panels and plots)."""
        for ack in self.sim.poll():
            if not ack.ok:
                self._message = f"rejected: {ack.reason}"
        if not self.sim.alive:
            self.controls.status.content = f"**{self.sim.death_message()}** — restart the app"
            return
        if self.sim.info.generation != self._generation:
            with self.server.atomic():
                self._rebuild()
        frames, self._since = self.sim.telemetry.since(self._since)
        self.plots.add(frames)
        frame = frames[-1] if frames else self.sim.telemetry.latest()
        if frame is None:
            return
        now = time.time()
        self.scene_updates += 1
        with self.server.atomic():
            self.scene.update(frame)
            self.gizmos.follow(frame)
            if now - self._last["panel"] >= 1.0 / PANEL_HZ:
                self._last["panel"] = now
                self.controls.show(frame, self._message)
                self.tasks.show(frame)
            if now - self._last["plot"] >= 1.0 / PLOT_HZ and self.plots.ready:
                self._last["plot"] = now
                self.plots.show()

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
