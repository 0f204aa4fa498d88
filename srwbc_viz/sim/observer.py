r"""The momentum observer: τ^ext estimated from the joint state and the applied torques (the engine's
``sensing="observer"``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from srwbc_viz.control.dynamics import mass_matrix

__all__ = ["MomentumObserver"]


class MomentumObserver:
    r"""Momentum-based estimate of τ^ext (generalized momentum observer, [34] of the paper).

    r(t) = K_O (p(t) − p(0) − ∫₀ᵗ (τ + Cᵀq̇ − g + r) ds), p = M q̇, so that ṙ = K_O (τ^ext − r):
    r converges to τ^ext with time constant 1/K_O.

    Args:
        model: Pinocchio model of the robot.
        gain: K_O [1/s].
        dt: Integration step [s].
    """

    def __init__(self, model: pin.Model, gain: float = 100.0, dt: float = 1e-3):
        self.model, self.data = model, model.createData()
        self.gain, self.dt = gain, dt
        self.r = np.zeros(model.nv)
        self._p0 = np.zeros(model.nv)
        self._integral = np.zeros(model.nv)
        self._rate = np.zeros(model.nv)

    def _terms(self, q, dq):
        M = mass_matrix(self.model, self.data, q)  # (not pin.crba's default convention: mimic joints)
        Cm = pin.computeCoriolisMatrix(self.model, self.data, q, dq)
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        return M, Cm, g

    def reset(self, q, dq) -> None:
        M, Cm, g = self._terms(q, dq)
        self._p0 = M @ dq
        self._integral[:] = 0.0
        self.r[:] = 0.0
        self._rate = Cm.T @ dq - g

    def update(self, q, dq, tau_applied) -> np.ndarray:
        """Advance by one step: ``tau_applied`` acted during the step that led to (q, q̇)."""
        self._integral += (tau_applied + self._rate + self.r) * self.dt
        M, Cm, g = self._terms(q, dq)
        self.r = self.gain * (M @ dq - self._p0 - self._integral)
        self._rate = Cm.T @ dq - g
        return self.r
