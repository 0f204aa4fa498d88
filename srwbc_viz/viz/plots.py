"""The GUI's live plots (tab *Plots*, a 10 s window), fed with every telemetry frame and redrawn a few times
a second: task error norms (lengths and angles apart), ‖dτ/dt‖ of the upper body, mean activation per level,
and — while the paper's Simulation #1 or #2 runs — the quantities of its Figs. 2–4.

Readable at any size: each plot's values are shown with an SI prefix chosen for the largest value in view
(µm, mm, mrad, kN m/s ...), the unit is in the axis label, and every legend entry carries its latest value.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import viser

from srwbc_viz.control import Task
from srwbc_viz.sim.telemetry import SessionInfo

__all__ = ["PLOT_WINDOW", "Plots", "si_scale"]

PLOT_WINDOW = 10.0  # [s]
_PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]
_PREFIXES = ((1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"))


def si_scale(values: np.ndarray) -> tuple[float, str]:
    """(factor, prefix) with which the largest |value| reads between 1 and 1000 (1, "" for all zeros)."""
    peak = float(np.nanmax(np.abs(values))) if np.size(values) else 0.0
    if not math.isfinite(peak) or peak == 0.0:
        return 1.0, ""
    for factor, prefix in _PREFIXES:
        if peak >= factor:
            return factor, prefix
    return _PREFIXES[-1]


class _Plot:
    """One uPlot panel: series named once, values scaled by an SI prefix, latest values in the legend."""

    def __init__(self, gui, title: str, unit: str, names: list[str], y_range: tuple[float, float] | None = None):
        self.title, self.unit, self.names = title, unit, names
        series = ({"label": "t [s]"},) + tuple({"label": n, "stroke": _PALETTE[k % len(_PALETTE)]}
                                               for k, n in enumerate(names))
        scales = {"x": {"time": False}}
        if y_range is not None:
            scales["y"] = {"auto": False, "range": y_range}
        self.handle = gui.add_uplot(tuple(np.zeros(2) for _ in series), series, title=title, scales=scales, aspect=1.6,
                                    axes=({"label": "t [s]"}, {"label": f"[{unit}]" if unit else ""}))
        self.scaled = y_range is None

    def show(self, t: np.ndarray, columns: list[np.ndarray]) -> None:
        factor, prefix = si_scale(np.stack(columns)) if self.scaled and columns else (1.0, "")
        unit = f"{prefix}{self.unit}"
        self.handle.series = ({"label": "t [s]"},) + tuple(
            {"label": f"{n}: {c[-1] / factor:.3g} {unit}".rstrip(), "stroke": _PALETTE[k % len(_PALETTE)]}
            for k, (n, c) in enumerate(zip(self.names, columns, strict=True)))
        self.handle.axes = ({"label": "t [s]"}, {"label": f"[{unit}]" if unit else ""})
        self.handle.data = (t,) + tuple(c / factor for c in columns)

    def remove(self) -> None:
        self.handle.remove()


class Plots:
    """The plots of one session over a ring of telemetry samples."""

    def __init__(self, server: viser.ViserServer, tab):
        self.gui = server.gui
        self.tab = tab
        self._history: deque = deque(maxlen=int(PLOT_WINDOW * 100) + 10)
        self._plots: list[tuple[_Plot, object]] = []
        self.names: tuple[str, ...] = ()

    def reset(self, info: SessionInfo) -> None:
        """A new session: forget the samples; one plot per error unit, the rates, activations, the paper's."""
        for plot, _ in self._plots:
            plot.remove()
        self._plots = []
        self._history.clear()
        self.names = info.task_names
        tasks = [Task.from_spec(s) for s in info.tasks]
        off = info.offsets
        with self.tab:
            for unit in dict.fromkeys(t.error_unit for t in tasks):
                idx = [i for i, t in enumerate(tasks) if t.error_unit == unit]
                kind = "position" if unit == "m" else ("angle / joint" if unit == "rad" else unit)
                self._add(_Plot(self.gui, f"Task error norms: {kind}", unit, [tasks[i].name for i in idx]),
                          lambda h, idx=idx: [h["err_norm"][:, i] for i in idx])
            self._add(_Plot(self.gui, "‖dτ/dt‖ upper body", "N m/s", ["‖dτ/dt‖"]), lambda h: [h["tau_rate"]])
            self._add(_Plot(self.gui, "Mean activation per level", "", list(self.names), (0.0, 1.05)),
                      lambda h: [h["act_mean"][:, i] for i in range(len(tasks))])
            if _paper_scenario(info) and len(tasks) >= 5:  # Figs. 2–4: tasks 2 and 4 (the TCP translations)
                for level in (1, 3):
                    s = slice(off[level], off[level + 1])
                    self._add(_Plot(self.gui, f"Paper: activations of task {level + 1} ({tasks[level].name})", "",
                                    [f"direction {k + 1}" for k in range(s.stop - s.start)], (0.0, 1.05)),
                              lambda h, s=s: [h["act"][:, k] for k in range(s.start, s.stop)])
            if str(info.scenario) == "sim2" and len(tasks) >= 5:  # Fig. 4: the desired impedance under the pushes
                stiffness = [np.diag(info.tasks[level].matrix("stiffness")) for level in (1, 3)]
                self._add(_Plot(self.gui, "Paper: TCP displacement along the force vs F/K", "m",
                                ["right (task 2)", "F/K right", "left (task 4)", "F/K left"]),
                          lambda h, stiffness=stiffness: _impedance(h, off, stiffness))

    def _add(self, plot: _Plot, columns) -> None:
        self._plots.append((plot, columns))

    def add(self, frames: list[np.ndarray]) -> None:
        for f in frames:
            self._history.append((f["t"], f["err_norm"].copy(), float(f["tau_rate"]), f["act_mean"].copy(),
                                  f["act"].copy(), f["err"].copy(), f["fext"].copy()))

    @property
    def ready(self) -> bool:
        return len(self._history) > 2

    def show(self) -> None:
        hist = list(self._history)
        t = np.array([h[0] for h in hist])
        keep = t >= t[-1] - PLOT_WINDOW
        stride = max(1, int(keep.sum() // 400))
        idx = np.flatnonzero(keep)[::stride]
        h = {key: np.array([hist[k][j] for k in idx]) for j, key in
             enumerate(("t", "err_norm", "tau_rate", "act_mean", "act", "err", "fext"))}
        for plot, columns in self._plots:
            plot.show(h["t"], columns(h))


def _paper_scenario(info: SessionInfo) -> bool:
    return str(info.scenario) in ("sim1", "sim2")


def _impedance(h: dict, off, stiffness) -> list[np.ndarray]:
    """The TCP translation errors along their collocated force, and F/K along it (Fig. 4's desired impedance)."""
    out = []
    for level, k in zip((1, 3), stiffness, strict=True):
        s = slice(off[level], off[level + 1])
        f, e = h["fext"][:, s], h["err"][:, s]
        norm = np.linalg.norm(f, axis=1)
        unit = np.divide(f, norm[:, None], out=np.zeros_like(f), where=norm[:, None] > 0)
        out.append(np.einsum("ij,ij->i", e, unit))
        out.append(norm * np.einsum("ij,j,ij->i", unit, 1.0 / np.maximum(k, 1e-12), unit))  # ‖F‖ uᵀ K⁻¹ u
    return out
