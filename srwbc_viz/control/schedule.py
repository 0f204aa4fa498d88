r"""Thresholds and their fades: δᵢ from the reflected-mass limit, hᵢ from the activation width, and the
enable/disable ramps of Section V.

δᵢ = 1/sqrt(max_reflected_inertiaᵢ) (Section III-A); a disabled task's δ is multiplied by the disable
factor (the paper: 50), reached over ``fade_time`` with a C² ramp of the exponent, so that the
activations fade over many steps; enabling ramps back. The hierarchy is never rebuilt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from srwbc_viz.control.params import TASK_PARAMETERS, ControllerParams
from srwbc_viz.control.tasks import TaskSpec

__all__ = ["ThresholdSchedule", "smoothstep"]


def smoothstep(u: float) -> float:
    """C² ramp 0 → 1 on [0, 1] (the quintic of (17))."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


class ThresholdSchedule:
    r"""Per level: the limit (kg or kg m²), the width ratio h/δ, enabled, and the fade in progress.

    Writes the effective δᵢ and hᵢ into ``delta`` and ``width`` (the workspace's arrays) in :meth:`update`.
    """

    def __init__(self, specs: Sequence[TaskSpec], params: ControllerParams, delta: np.ndarray, width: np.ndarray):
        self.params = params
        self.delta, self.width = delta, width
        self.max_reflected_inertia = np.array([s.max_reflected_inertia for s in specs])
        self.activation_width_ratio = np.array([s.activation_width_ratio for s in specs])
        self.enabled = np.array([s.enabled for s in specs])
        r = len(specs)
        self._s = np.array([0.0 if s.enabled else 1.0 for s in specs])  # 0: enabled, 1: disabled
        self._from = self._s.copy()
        self._to = self._s.copy()
        self._t0 = np.full(r, math.nan)
        self._dirty = True
        self._fading = False
        self.update(0.0)

    def set_enabled(self, i: int, enabled: bool) -> None:
        """Start the fade of level i towards enabled (δ) or disabled (δ·disable_factor) at the next update."""
        self.enabled[i] = bool(enabled)
        self._from[i] = self._s[i]
        self._to[i] = 0.0 if enabled else 1.0
        self._t0[i] = math.nan
        self._fading = True

    def set_max_reflected_inertia(self, i: int, value: float) -> None:
        self.max_reflected_inertia[i] = TASK_PARAMETERS["max_reflected_inertia"].validate(value)
        self._dirty = True

    def set_activation_width_ratio(self, i: int, ratio: float) -> None:
        self.activation_width_ratio[i] = TASK_PARAMETERS["activation_width_ratio"].validate(ratio)
        self._dirty = True

    def finish(self) -> None:
        """End every fade now (a reset)."""
        self._s[:] = self._to
        self._from[:] = self._to
        self._t0[:] = -math.inf
        self._dirty = True

    @property
    def fading(self) -> np.ndarray:
        """(r,) bool: levels whose threshold is ramping."""
        return self._s != self._to

    def update(self, t: float) -> None:
        """Effective δᵢ = δᵢ·disable_factor^sᵢ(t) and hᵢ = ratio·δᵢ, sᵢ ramping 0 ↔ 1 on enable/disable."""
        if not (self._dirty or self._fading):
            return
        T = self.params.fade_time
        for i in np.flatnonzero(self._s != self._to):
            if math.isnan(self._t0[i]):
                self._t0[i] = t
            u = 1.0 if T <= 0 else (t - self._t0[i]) / T
            s = self._from[i] + (self._to[i] - self._from[i]) * smoothstep(u)
            self._s[i] = self._to[i] if u >= 1.0 else s
        base = 1.0 / np.sqrt(self.max_reflected_inertia)
        for i in range(len(base)):
            delta = base[i] * self.params.disable_factor ** self._s[i]
            self.delta[i] = delta
            self.width[i] = self.activation_width_ratio[i] * delta
        self._dirty = False
        self._fading = bool(np.any(self._s != self._to))
