r"""Position of the robot's centre of mass: x = c [m] (world), 3 coordinates, threshold in kg.

c = Σₖ mₖ cₖ / m over the bodies. Its Jacobian is the linear part of Pinocchio's centroidal momentum
matrix divided by the total mass, J_c = A_g,lin / m (the linear momentum is m ċ = A_g,lin q̇), and
J̇_c = Ȧ_g,lin / m (``computeCentroidalMapTimeVariation``). Λ of this level is the mass the robot
reflects when its centre of mass is pushed: with a fixed base, less than m in the directions the base
does not carry.

An applied wrench is collocated to it as its force (whatever the link): the sum of the external forces
is what changes the linear momentum m ċ. With a fixed base the share of τ^ext this does not explain is
left to the lower levels (and to null-space compliance (30) on the posture level).

The task runs its Jacobians in Python before the compiled step (``kernel_kind`` is ``KIND_OTHER``);
a step with it costs a few µs more.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from srwbc_viz.control.tasks.base import Task

__all__ = ["CenterOfMassTask"]


class CenterOfMassTask(Task):
    """The centre of mass of the whole robot; x = c [m]."""

    kind = "center_of_mass"
    threshold_unit = "kg"
    threshold_range = (1.0, 500.0, 1.0)

    def __init__(self, name: str, stiffness, damping, max_reflected_inertia: float, **kw):
        super().__init__(name, stiffness, damping, max_reflected_inertia, **kw)

    def _setup(self, options: Mapping[str, Any]) -> None:
        self._model = None
        self._data = None
        self._at: tuple[int, int] | None = None  # (id of the dynamics, its update count) of the cache

    @classmethod
    def dimension(cls, options: Mapping[str, Any]) -> int:
        return 3

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return ("x", "y", "z")

    @property
    def anchor(self) -> str:
        return "center_of_mass"

    def bind(self, model: pin.Model, frame_slots: Mapping[str, int]) -> None:
        self._model = model
        self._data = model.createData()
        self._mass = float(sum(inertia.mass for inertia in model.inertias))
        self._at = None

    def _update(self, dyn) -> pin.Data:
        key = (id(dyn), dyn.updates)
        if self._at != key:
            pin.computeCentroidalMapTimeVariation(self._model, self._data, dyn.q, dyn.dq)
            self._at = key
        return self._data

    def jacobian(self, dyn, out):
        out[:] = self._update(dyn).Ag[:3] / self._mass

    def jacobian_dot(self, dyn, out):
        out[:] = self._update(dyn).dAg[:3] / self._mass

    def current(self, dyn, q):
        return np.array(self._update(dyn).com[0])

    def error(self, dyn, q, reference_position, out):
        out[:] = self._update(dyn).com[0] - reference_position

    def anchor_pose(self, dyn):
        return np.array(self._update(dyn).com[0]), np.eye(3)

    def reference_from_pose(self, position, rotation):
        return np.asarray(position, dtype=float).copy()

    def target_pose(self, reference_position, position, rotation):
        return np.asarray(reference_position, dtype=float), rotation

    def collocate(self, dyn, force, torque, point, wrench_joint):
        return np.asarray(force, dtype=float).copy()
