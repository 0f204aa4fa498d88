"""The GUI's panels: run controls and status, one folder per priority level, constant wrenches.

Each panel is a small class over the viser server: it builds its widgets once, sends commands from
their callbacks (only when a *person* changed them) and shows a telemetry frame in :meth:`show`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import viser

from srwbc_viz.control import Task
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.telemetry import STATUS_DIVERGED, STATUS_PAUSED, TRANSITION_CODES, SessionInfo

__all__ = ["FORCE_RANGE", "TORQUE_RANGE", "ControlPanel", "EditGuard", "PushPanel", "TaskPanels"]

EDIT_HOLD = 1.0         # [s] a widget a person just edited is not overwritten by the engine's value
FORCE_RANGE = 200.0     # [N] wrench sliders
TORQUE_RANGE = 50.0     # [N m]
TRANSITIONS = tuple(TRANSITION_CODES)
GIZMO_MODES = ("push: drag to apply a spring force", "move targets", "off")

Send = Callable[[C.Command], object]


class EditGuard:
    """Sends a command when a person edits a widget, and keeps the engine's value from overwriting the
    widget for EDIT_HOLD seconds after that (their command is on its way; resetting the widget to the
    engine's older value meanwhile would make it flicker back)."""

    def __init__(self, send: Send):
        self.send = send
        self._edited: dict[int, float] = {}  # id(widget) -> when a person last edited it

    def on_edit(self, handle, make_command: Callable[[object], C.Command]) -> None:
        """Send ``make_command(value)`` when a *person* changes ``handle`` (app-side syncs have no
        client). Async, so it runs on viser's event loop right after viser stored the person's value —
        a thread-pool callback could read ``handle.value`` only after :meth:`sync` had reset it to the
        engine's older value, and drop the edit."""

        async def callback(event) -> None:
            if event.client is None:
                return
            self._edited[id(handle)] = time.monotonic()
            self.send(make_command(handle.value))

        handle.on_update(callback)

    def sync(self, handle, value) -> None:
        """Show the engine's value, unless a person edited the widget in the last EDIT_HOLD seconds."""
        if time.monotonic() - self._edited.get(id(handle), -math.inf) >= EDIT_HOLD:
            handle.value = value


class ControlPanel:
    """Tab *Simulation*: status line, divergence alert, run buttons, speed, scenario, transition mode,
    null-space compliance, gizmo mode, messages."""

    def __init__(self, server: viser.ViserServer, tab, guard: EditGuard, scenarios: tuple[str, ...],
                 scenario: str, resolve: Callable[[str], str] = lambda label: label):
        gui = server.gui
        self.server = server
        self.guard = guard
        with tab:
            self.status = gui.add_markdown("starting…")
            self.alert = gui.add_markdown("", visible=False)
            self.alert_reset = gui.add_button("Reset after divergence", color="red", visible=False)
            buttons = gui.add_button_group("Run", ("Pause", "Play", "Step", "Reset"))
            self.speed = gui.add_slider("Speed", min=0.1, max=2.0, step=0.05, initial_value=1.0)
            self.scenario = gui.add_dropdown("Scenario", scenarios, initial_value=scenario)
            self.transition = gui.add_dropdown("Transition", TRANSITIONS, initial_value="smooth")
            self.nsc = gui.add_checkbox("Null-space compliance (30)", initial_value=False)
            self.gizmo_mode = gui.add_dropdown("Gizmos", GIZMO_MODES, initial_value=GIZMO_MODES[0])
            self.messages = gui.add_markdown("")

        @buttons.on_click
        def _(event) -> None:
            value = event.target.value
            guard.send({"Pause": C.Pause(), "Play": C.Resume(), "Step": C.SingleStep(1), "Reset": C.Reset()}[value])

        @self.alert_reset.on_click
        def _(_event) -> None:
            guard.send(C.Reset())
            guard.send(C.Resume())

        guard.on_edit(self.speed, lambda v: C.SetSpeed(float(v)))
        guard.on_edit(self.scenario, lambda v: C.LoadScenario(resolve(v)))
        guard.on_edit(self.transition, lambda v: C.SetTransition(v))
        guard.on_edit(self.nsc, lambda v: C.SetNullSpaceCompliance(bool(v)))

    @property
    def mode(self) -> str:
        """"push", "targets" or "off"."""
        return ("push", "targets", "off")[GIZMO_MODES.index(self.gizmo_mode.value)]

    def show(self, frame: np.ndarray, message: str) -> None:
        status = int(frame["status"])
        state = {STATUS_PAUSED: "paused", STATUS_DIVERGED: "diverged"}.get(status, "running")
        clients = len(self.server.get_clients())
        self.status.content = (
            f"**{state}** · t = {frame['t']:.2f} s · realtime factor {frame['rtf']:.2f} · "
            f"controller {frame['ctrl_us']:.0f} µs/step · tick p99 {frame['tick_p99_us']:.0f} µs · "
            f"lag events {int(frame['lag_events'])} · clients {clients}")
        paused_by = frame["message"].decode()
        self.alert.content = f"⚠️ **The simulation paused itself** — {paused_by}" if paused_by else ""
        self.alert.visible = bool(paused_by)
        self.alert_reset.visible = status == STATUS_DIVERGED
        self.messages.content = message
        self.guard.sync(self.transition, TRANSITIONS[int(frame["transition"])])
        self.guard.sync(self.nsc, bool(frame["nsc"]))
        self.guard.sync(self.speed, float(round(frame["speed"] / 0.05) * 0.05))


@dataclass
class _Level:
    folder: object
    enabled: object
    threshold: object
    width: object
    bars: list
    info: object
    block: slice
    last_bars: np.ndarray = field(default_factory=lambda: np.zeros(0))


class TaskPanels:
    """Tab *Tasks*: one folder per priority level, in order: its kind and dimension, enabled, the
    threshold as the largest reflected mass/inertia in the task's unit, the activation width h/δ, an
    activation bar per singular direction, σ against δ, the rank and the largest reflected inertia."""

    def __init__(self, server: viser.ViserServer, tab, guard: EditGuard, info: SessionInfo,
                 frame: np.ndarray | None):
        gui = server.gui
        self.guard = guard
        self.levels: list[_Level] = []
        off = info.offsets
        with tab:
            for i, spec in enumerate(info.tasks):
                task = Task.from_spec(spec)
                dim = off[i + 1] - off[i]
                folder = gui.add_folder(f"{i + 1}. {spec.name}", expand_by_default=(i < 3))
                lo, hi, step = task.threshold_range
                value = float(frame["max_refl_setting"][i]) if frame is not None else spec.max_reflected_inertia
                ratio = float(frame["width_ratio"][i]) if frame is not None else spec.activation_width_ratio
                with folder:
                    gui.add_markdown(f"*{spec.kind.replace('_', ' ')}, m = {dim}*")
                    enabled = gui.add_checkbox("enabled", initial_value=frame is None or bool(frame["enabled"][i]))
                    threshold = gui.add_slider(f"max reflected [{task.threshold_unit}]", min=min(lo, value),
                                               max=max(hi, value), step=step, initial_value=value)
                    width = gui.add_slider("activation width h/δ", min=0.05, max=0.95, step=0.05, initial_value=ratio)
                    bars = [gui.add_progress_bar(100.0, color="teal") for _ in range(dim)]
                    text = gui.add_markdown("")
                name = spec.name
                guard.on_edit(enabled, lambda v, name=name: C.SetEnabled(name, bool(v)))
                guard.on_edit(threshold, lambda v, name=name: C.SetThreshold(name, float(v)))
                guard.on_edit(width, lambda v, name=name: C.SetActivationWidth(name, float(v)))
                self.levels.append(_Level(folder, enabled, threshold, width, bars, text, slice(off[i], off[i + 1]),
                                          np.full(dim, 100.0)))

    def remove(self) -> None:
        for level in self.levels:
            level.folder.remove()
        self.levels = []

    def show(self, frame: np.ndarray) -> None:
        sync = self.guard.sync
        for i, lw in enumerate(self.levels):
            s = lw.block
            sync(lw.enabled, bool(frame["enabled"][i]))
            setting = float(frame["max_refl_setting"][i])
            if lw.threshold.min <= setting <= lw.threshold.max:
                sync(lw.threshold, setting)
            sync(lw.width, float(round(frame["width_ratio"][i] / 0.05) * 0.05))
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


class PushPanel:
    """Tab *Push*: a constant wrench (world axes) at an interaction point, set with six sliders."""

    def __init__(self, server: viser.ViserServer, tab, send: Send):
        gui = server.gui
        self.send = send
        self._wrench: dict[str, np.ndarray] = {}  # per interaction point: the slider values set there
        with tab:
            gui.add_markdown("Drag a gizmo (Gizmos: push) to pull a point with a spring; "
                             "or set a constant wrench (world axes) at an interaction point:")
            self.point = gui.add_dropdown("Interaction point", ("(none)",), initial_value="(none)")
            self.sliders = [gui.add_slider(label, min=-FORCE_RANGE, max=FORCE_RANGE, step=1.0, initial_value=0.0)
                            for label in ("Fx [N]", "Fy [N]", "Fz [N]")]
            self.sliders += [gui.add_slider(label, min=-TORQUE_RANGE, max=TORQUE_RANGE, step=0.5, initial_value=0.0)
                             for label in ("Tx [N m]", "Ty [N m]", "Tz [N m]")]
            clear = gui.add_button("Clear wrench")
            clear_all = gui.add_button("Clear all wrenches")
            self.extra_link = gui.add_dropdown("Extra push gizmo at link", ("(none)",), initial_value="(none)")
        for slider in self.sliders:
            slider.on_update(self._on_slider)

        @self.point.on_update
        def _(event) -> None:
            if event.client is None:
                return
            for slider, v in zip(self.sliders, self._wrench.get(self.point.value, np.zeros(6)), strict=True):
                slider.value = float(v)  # a server-side assignment: the slider callback ignores it

        @clear.on_click
        def _(_event) -> None:
            link = self.point.value
            self._wrench.pop(link, None)
            self._zero_sliders()
            self.send(C.ClearWrench(f"sliders:{link}"))

        @clear_all.on_click
        def _(_event) -> None:
            self.reset()
            self.send(C.ClearWrench(None))

    def set_points(self, points: list[str], links: list[str]) -> None:
        """The interaction points (task anchors first, then the other links) and the extra gizmo's links."""
        self.point.options = tuple(points)
        self.point.value = points[min(1, len(points) - 1)]
        self.extra_link.options = ("(none)",) + tuple(links)

    def reset(self) -> None:
        """Forget every slider wrench and zero the sliders (sends nothing)."""
        self._wrench.clear()
        self._zero_sliders()

    def _zero_sliders(self) -> None:
        for slider in self.sliders:
            slider.value = 0.0

    def _on_slider(self, event) -> None:
        if event.client is None:  # set by the app (clear, point switch), not by a person
            return
        link = self.point.value
        values = np.array([s.value for s in self.sliders], dtype=float)
        self._wrench[link] = values
        if np.all(values == 0.0):
            self.send(C.ClearWrench(f"sliders:{link}"))
        else:
            self.send(C.ApplyWrench(f"sliders:{link}", link, tuple(values[:3]), tuple(values[3:])))
