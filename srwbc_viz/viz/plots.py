"""The GUI's live plots (tab *Plots*, a 10 s window): task error norms, ‖dτ/dt‖ of the upper body, mean
activation per level. Fed with every telemetry frame; redrawn a few times a second."""

from __future__ import annotations

from collections import deque

import numpy as np
import viser

__all__ = ["PLOT_WINDOW", "Plots"]

PLOT_WINDOW = 10.0  # [s]
_PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]


class Plots:
    """uPlot panels over a ring of (t, error norms, ‖dτ/dt‖, mean activations) samples."""

    def __init__(self, server: viser.ViserServer, tab):
        gui = server.gui
        self._history: deque = deque(maxlen=int(PLOT_WINDOW * 100) + 10)
        self.names: tuple[str, ...] = ()
        with tab:
            empty = (np.zeros(2), np.zeros(2))
            self.err = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "-"}), title="Task error norms",
                                     scales={"x": {"time": False}}, aspect=1.6)
            rate_series = ({"label": "t [s]"}, {"label": "‖dτ/dt‖ [N m/s]", "stroke": "#c0392b"})
            self.rate = gui.add_uplot(empty, rate_series, title="‖dτ/dt‖ upper body", scales={"x": {"time": False}},
                                      aspect=1.6)
            self.act = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "-"}), title="Mean activation per level",
                                     scales={"x": {"time": False}, "y": {"auto": False, "range": (0.0, 1.05)}},
                                     aspect=1.6)

    def reset(self, names: tuple[str, ...]) -> None:
        """A new session: forget the samples; ``names`` label the levels."""
        self._history.clear()
        self.names = tuple(names)

    def add(self, frames: list[np.ndarray]) -> None:
        for f in frames:
            self._history.append((f["t"], f["err_norm"].copy(), f["tau_rate"], f["act_mean"].copy()))

    @property
    def ready(self) -> bool:
        return len(self._history) > 2

    def show(self) -> None:
        hist = list(self._history)
        t = np.array([h[0] for h in hist])
        keep = t >= t[-1] - PLOT_WINDOW
        stride = max(1, int(keep.sum() // 400))
        idx = np.flatnonzero(keep)[::stride]
        t = t[idx]
        err = np.array([hist[k][1] for k in idx])
        rate = np.array([hist[k][2] for k in idx])
        act = np.array([hist[k][3] for k in idx])
        series = ({"label": "t [s]"},) + tuple({"label": n, "stroke": _PALETTE[k % len(_PALETTE)]}
                                               for k, n in enumerate(self.names))
        self.err.series = series
        self.err.data = (t,) + tuple(err[:, k] for k in range(err.shape[1]))
        self.rate.data = (t, rate)
        self.act.series = series
        self.act.data = (t,) + tuple(act[:, k] for k in range(act.shape[1]))
