r"""Task kinds: what a priority level controls, its coordinates, error and Jacobian rows.

A task is a small object with a uniform interface; priority, gains, threshold and activation width
are attributes, not subclasses. Frame tasks use one frame's LOCAL_WORLD_ALIGNED Jacobian (world
axes, frame origin), so they work for any frame of any URDF:

============== === ================================ ============================== ===========
kind            m  coordinates xᵢ                    error x̃ᵢ                       Jacobian rows
============== === ================================ ============================== ===========
platform_pose   3  (x, y, yaw) of the frame          (x − x_d, y − y_d, wrap(ψ−ψ_d)) vx, vy, ωz
translation     3  frame origin p [m]                p − p_d                         vx, vy, vz
rotation        3  frame rotation R                  log(R R_dᵀ) (world axes) [rad]  ωx, ωy, ωz
posture        n_j joint positions q_j               q_j − q_j,d                     rows of I
============== === ================================ ============================== ===========

Velocities are ẋᵢ = Jᵢ q̇ (for rotation: the angular velocity ω in world axes), the error rate is
ẋᵢ − ẋᵢ,des.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pinocchio as pin

from srwbc_viz.control import kernel
from srwbc_viz.errors import InvalidTask

__all__ = [
    "FrameTask",
    "PlatformPoseTask",
    "PostureTask",
    "Reference",
    "RotationTask",
    "Task",
    "TranslationTask",
    "make_task",
]


@dataclass
class Reference:
    """Desired trajectory sample of one task: x_des, ẋ_des, ẍ_des (ẋ, ẍ have m entries)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class Task:
    r"""One priority level.

    Args:
        name: Unique name.
        dim: Task dimension mᵢ.
        stiffness: K̄ᵢ: m numbers (diagonal) or an m×m symmetric positive semi-definite matrix
            [N/m, Nm/rad].
        damping: D̄ᵢ, same form [Ns/m, Nms/rad].
        max_reflected_inertia: Largest eigenvalue of Λᵢ before a direction is truncated
            [kg or kg m²]; the threshold is δᵢ = 1/sqrt(max_reflected_inertia) (Section III-A).
        activation_width_ratio: hᵢ/δᵢ of (17), 0 < ratio < 1 (the paper: 0.4).
        impedance_only: Drop F_ff and F_comp^dyn (Remark 2, the paper's posture level).
        enabled: Start enabled (disabled: δ multiplied by the controller's disable factor).
    """

    kind: ClassVar[str] = ""
    #: Code of the kernel's fused error computation (KIND_OTHER: the controller calls ``error``).
    kernel_kind: ClassVar[int] = kernel.KIND_OTHER

    def __init__(self, name: str, dim: int, stiffness, damping, max_reflected_inertia: float,
                 activation_width_ratio: float = 0.4, impedance_only: bool = False, enabled: bool = True):
        self.name = name
        self.dim = int(dim)
        self.stiffness = self._gain_matrix(stiffness, "stiffness")
        self.damping = self._gain_matrix(damping, "damping")
        if not (max_reflected_inertia > 0 and math.isfinite(max_reflected_inertia)):
            raise InvalidTask(f"task {name!r}: max_reflected_inertia must be > 0, got {max_reflected_inertia}")
        if not 0 < activation_width_ratio < 1:
            raise InvalidTask(f"task {name!r}: activation_width_ratio must be in (0, 1), got {activation_width_ratio}")
        self.max_reflected_inertia = float(max_reflected_inertia)
        self.activation_width_ratio = float(activation_width_ratio)
        self.impedance_only = bool(impedance_only)
        self.enabled = bool(enabled)
        self.reference: Reference | None = None

    @property
    def threshold(self) -> float:
        """δᵢ = 1/sqrt(max_reflected_inertia) of the enabled task."""
        return 1.0 / math.sqrt(self.max_reflected_inertia)

    def _gain_matrix(self, value, what: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0:
            arr = np.full(self.dim, float(arr))
        if arr.shape == (self.dim,):
            arr = np.diag(arr)
        if arr.shape != (self.dim, self.dim):
            raise InvalidTask(f"task {self.name!r}: {what} must be {self.dim} numbers or a "
                              f"{self.dim}x{self.dim} matrix, got shape {np.shape(value)}")
        if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(arr).min() < -1e-12 or not np.isfinite(arr).all():
            raise InvalidTask(f"task {self.name!r}: {what} must be symmetric positive semi-definite")
        return arr

    # -- interface used by the controller -------------------------------------------------------
    def bind(self, model: pin.Model, frame_slots: dict[str, int]) -> None:
        """Resolve names against the model (called once by the controller)."""

    def jacobian(self, dyn, out: np.ndarray) -> None:
        """Write Jᵢ (m, n) to ``out``."""
        raise NotImplementedError

    def jacobian_dot(self, dyn, out: np.ndarray) -> None:
        """Write J̇ᵢ (m, n) to ``out``."""
        raise NotImplementedError

    def current(self, dyn, q: np.ndarray) -> np.ndarray:
        """Current task coordinates xᵢ in the reference's representation."""
        raise NotImplementedError

    def error(self, dyn, q: np.ndarray, out: np.ndarray) -> None:
        """Write x̃ᵢ = xᵢ − xᵢ,des (m,) to ``out``."""
        raise NotImplementedError

    def _position(self, position) -> np.ndarray:
        arr = np.asarray(position, dtype=float)
        if arr.shape != (self.dim,):
            raise InvalidTask(f"task {self.name!r}: position must have shape ({self.dim},), got {arr.shape}")
        return arr.copy()

    def make_reference(self, position, velocity=None, acceleration=None) -> Reference:
        """A validated reference (velocity and acceleration default to zero)."""
        pos = self._position(position)
        vel = np.zeros(self.dim) if velocity is None else np.asarray(velocity, dtype=float).copy()
        acc = np.zeros(self.dim) if acceleration is None else np.asarray(acceleration, dtype=float).copy()
        for what, arr in (("velocity", vel), ("acceleration", acc)):
            if arr.shape != (self.dim,) or not np.isfinite(arr).all():
                raise InvalidTask(f"task {self.name!r}: {what} must be {self.dim} finite numbers, got {arr}")
        if not np.isfinite(pos).all():
            raise InvalidTask(f"task {self.name!r}: position must be finite, got {pos}")
        return Reference(pos, vel, acc)


class FrameTask(Task):
    """A task on one frame's pose; ``rows`` selects rows of its LOCAL_WORLD_ALIGNED Jacobian."""

    rows: ClassVar[tuple[int, ...]] = ()

    def __init__(self, name: str, frame: str, stiffness, damping, max_reflected_inertia: float, **kw):
        super().__init__(name, len(self.rows), stiffness, damping, max_reflected_inertia, **kw)
        self.frame = frame
        self.slot = -1

    def bind(self, model: pin.Model, frame_slots: dict[str, int]) -> None:
        self.slot = frame_slots[self.frame]

    def jacobian(self, dyn, out: np.ndarray) -> None:
        out[:] = dyn.J6[self.slot][self.rows, :]

    def jacobian_dot(self, dyn, out: np.ndarray) -> None:
        out[:] = dyn.dJ6[self.slot][self.rows, :]


class TranslationTask(FrameTask):
    """Translational impedance of a frame origin; x = p [m]."""

    kind = "translation"
    kernel_kind = kernel.KIND_TRANSLATION
    rows = (0, 1, 2)

    def current(self, dyn, q):
        return dyn.p[self.slot].copy()

    def error(self, dyn, q, out):
        out[:] = dyn.p[self.slot] - self.reference.position


class RotationTask(FrameTask):
    r"""Rotational impedance of a frame; x = R, error log(R R_dᵀ) in world axes [rad].

    A reference position is a 3×3 rotation matrix or a unit quaternion (w, x, y, z).
    """

    kind = "rotation"
    kernel_kind = kernel.KIND_ROTATION
    rows = (3, 4, 5)

    def _position(self, position) -> np.ndarray:
        arr = np.asarray(position, dtype=float)
        if arr.shape == (4,):
            w, x, y, z = arr / np.linalg.norm(arr)
            arr = pin.Quaternion(w, x, y, z).toRotationMatrix()
        if arr.shape != (3, 3) or not np.allclose(arr @ arr.T, np.eye(3), atol=1e-6) or np.linalg.det(arr) < 0:
            raise InvalidTask(f"task {self.name!r}: orientation must be a rotation matrix or quaternion (w, x, y, z)")
        return np.array(arr, dtype=float)

    def current(self, dyn, q):
        return dyn.R[self.slot].copy()

    def error(self, dyn, q, out):
        kernel.log3(dyn.R[self.slot] @ self.reference.position.T, out)


class PlatformPoseTask(FrameTask):
    """Planar pose of a frame: x = (x, y, yaw) [m, m, rad]."""

    kind = "platform_pose"
    kernel_kind = kernel.KIND_PLATFORM
    rows = (0, 1, 5)

    def current(self, dyn, q):
        R, p = dyn.R[self.slot], dyn.p[self.slot]
        return np.array([p[0], p[1], math.atan2(R[1, 0], R[0, 0])])

    def error(self, dyn, q, out):
        R, p = dyn.R[self.slot], dyn.p[self.slot]
        ref = self.reference.position
        out[0] = p[0] - ref[0]
        out[1] = p[1] - ref[1]
        out[2] = kernel.wrap_angle(math.atan2(R[1, 0], R[0, 0]) - ref[2])


class PostureTask(Task):
    """Joint impedance over a set of joints (all by default); x = q_j [rad or m]."""

    kind = "posture"
    kernel_kind = kernel.KIND_POSTURE

    def __init__(self, name: str, stiffness, damping, max_reflected_inertia: float,
                 joints: Sequence[str] | None = None, *, n_joints: int | None = None, **kw):
        self.joints = None if joints is None else tuple(joints)
        dim = len(self.joints) if self.joints is not None else n_joints
        if dim is None:
            raise InvalidTask(f"task {name!r}: give the posture joints (or n_joints for all)")
        super().__init__(name, dim, stiffness, damping, max_reflected_inertia, **kw)
        self.index = np.arange(dim)

    def bind(self, model: pin.Model, frame_slots: dict[str, int]) -> None:
        names = list(model.names)[1:]
        joints = self.joints if self.joints is not None else tuple(names)
        if len(joints) != self.dim:
            raise InvalidTask(f"task {self.name!r}: dimension {self.dim} does not match {len(joints)} joints")
        idx = []
        for j in joints:
            if j not in names:
                raise InvalidTask(f"task {self.name!r}: joint {j!r} is not in the model; joints: {', '.join(names)}")
            idx.append(model.joints[model.getJointId(j)].idx_v)
        self.joints = tuple(joints)
        self.index = np.array(idx, dtype=np.int64)

    @property
    def covers_all_joints(self) -> bool:
        return sorted(self.index.tolist()) == list(range(self.dim)) and self.dim > 0

    def jacobian(self, dyn, out):
        out[:] = 0.0
        out[np.arange(self.dim), self.index] = 1.0

    def jacobian_dot(self, dyn, out):
        out[:] = 0.0

    def current(self, dyn, q):
        return np.asarray(q, dtype=float)[self.index].copy()

    def error(self, dyn, q, out):
        out[:] = q[self.index] - self.reference.position


_KINDS: dict[str, type[Task]] = {cls.kind: cls for cls in (PlatformPoseTask, TranslationTask, RotationTask,
                                                            PostureTask)}


def make_task(kind: str, **fields) -> Task:
    """Build a task of ``kind`` (platform_pose, translation, rotation, posture) from keyword fields."""
    try:
        cls = _KINDS[kind]
    except KeyError:
        raise InvalidTask(f"unknown task kind {kind!r}; kinds: {', '.join(_KINDS)}") from None
    return cls(**fields)
