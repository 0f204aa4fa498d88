r"""Pinocchio terms of the robot dynamics (1) and the task frames' kinematics at one state."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from srwbc_viz.control import kernel
from srwbc_viz.errors import InvalidTask

__all__ = ["RobotDynamics", "link_frame", "mass_matrix"]

_WORLD = (pin.Convention.WORLD,) if hasattr(pin, "Convention") else ()


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """M(q) [kg m², kg], symmetric, a new array, from Pinocchio's CRBA in the WORLD convention: in its default
    (LOCAL) convention Pinocchio 4.1 accumulates the off-diagonal terms of mimic joints across calls on one
    ``data`` (tests/test_task_self_collision.py shows it), so a ``data`` kept between calls needs WORLD."""
    M = pin.crba(model, data, np.asarray(q, dtype=float), *_WORLD)
    return np.triu(M) + np.triu(M, 1).T


def link_frame(model: pin.Model, name: str) -> int:
    """The frame id of a link (its BODY frame when a joint has the same name), else of any frame so named."""
    if model.existFrame(name, pin.FrameType.BODY):
        return model.getFrameId(name, pin.FrameType.BODY)
    return model.getFrameId(name)


class RobotDynamics:
    r"""Owns a Pinocchio model and data; one :meth:`update` per control step.

    After ``update(q, q̇)``:
      * ``M`` (n, n): inertia matrix, armature included (``model.armature``).
      * ``C`` (n, n): Coriolis/centrifugal matrix with Ṁ = C + Cᵀ (Pinocchio's passivity-consistent
        ``computeCoriolisMatrix``); μ of (12b) relies on this.
      * ``g`` (n,): generalized gravity.
      * ``J6[k]``, ``dJ6[k]`` (6, n): Jacobian of frame k and its time derivative, both in the
        LOCAL_WORLD_ALIGNED convention (origin velocity and angular velocity in world axes), so that
        ẍ = J q̈ + J̇ q̇ for the frame's origin position and angular velocity.
      * ``T[k]`` (4, 4): T_world_frame, with views ``R[k]`` (3, 3) and ``p[k]`` (3,).
      * ``Jw``, ``dJw`` (6, n): Pinocchio's joint Jacobians (WORLD convention) and their time variation.
      * ``q``, ``dq``: the state of the last update; ``updates``: how many updates so far (a task that
        caches its own terms keys them on it).

    Arrays are reused between updates (the controller's workspace holds views of them); copy what you keep.
    """

    def __init__(self, model: pin.Model, frame_names: Sequence[str]):
        if model.nq != model.nv:
            raise InvalidTask(
                f"model has nq = {model.nq} != nv = {model.nv}; only revolute and prismatic "
                "joints are supported (give continuous joints limits)"
            )
        self.model = model
        self.data = model.createData()
        self.n = model.nv
        self.frame_names = tuple(frame_names)
        self.frame_ids = []
        for name in self.frame_names:
            if not model.existFrame(name):
                frames = ", ".join(f.name for f in model.frames)
                raise InvalidTask(f"frame {name!r} is not in the model; frames: {frames}")
            self.frame_ids.append(link_frame(model, name))
        nf = len(self.frame_ids)
        self.support = np.zeros((nf, self.n), dtype=np.int64)  # joints moving each frame
        for f, fid in enumerate(self.frame_ids):
            for j in model.supports[model.frames[fid].parentJoint]:
                if j > 0:
                    self.support[f, model.joints[j].idx_v] = 1
        # M, C, g are views of Pinocchio's own buffers (updated in place, no copy per step), unless
        # this Pinocchio fills only the upper triangle of M (versions before 4): then M is a copy,
        # symmetrized at each update. C stays column-major (the kernels read it column by column).
        data = self.data
        # CRBA in the WORLD convention (Pinocchio ≥ 3) is ~2 µs faster than LOCAL for the same M.
        convention = getattr(pin, "Convention", None)
        self._crba_args = (convention.WORLD,) if convention is not None else ()
        pin.crba(model, data, pin.neutral(model), *self._crba_args)
        M0 = data.M
        self._full_M = bool(np.array_equal(M0, M0.T))
        # Eigen is column-major; M is symmetric, so its transpose is the same matrix with contiguous rows
        # (the kernels read M row by row).
        self.M = data.M.T if self._full_M else np.zeros((self.n, self.n))
        self.C = data.C
        self.g = data.g
        # Mimic joints (Pinocchio's, no coordinate of their own) give data.J a column each: the frame Jacobians
        # are then Pinocchio's own (mimic columns folded onto their masters), not the kernels' transform of data.J.
        self.mimic = getattr(model, "nvExtended", model.nv) > model.nv
        self.Jw = data.J if not self.mimic else np.zeros((6, self.n))  # joints' WORLD Jacobians, their time variation
        self.dJw = data.dJ if not self.mimic else np.zeros((6, self.n))
        self.J6 = np.zeros((nf, 6, self.n))
        self.dJ6 = np.zeros((nf, 6, self.n))
        self.T = np.zeros((nf, 4, 4))  # T_world_frame; R and p are views into it
        self.R = self.T[:, :3, :3]
        self.p = self.T[:, :3, 3]
        self._zeros = np.zeros(self.n)
        self.q = pin.neutral(model)
        self.dq = np.zeros(self.n)
        self.updates = 0
        self._data_at_q = False
        self._coriolis_fills_jacobians = self._check_coriolis_fills_jacobians()
        # (not with mimic joints: their placements follow their masters' coordinates, which the kernel's tree
        # does not model; Pinocchio computes T, g and the frame Jacobians then)
        self.tree_in_kernel = not self.mimic and all(self._joint_axis(j) is not None for j in range(1, model.njoints))

    def _joint_axis(self, j: int) -> tuple[bool, np.ndarray] | None:
        """(revolute, unit axis in the joint frame) of a 1-DOF revolute or prismatic joint, else None."""
        jm = self.model.joints[j]
        if jm.nq != 1 or jm.nv != 1:
            return None
        jd = jm.createData()
        jm.calc(jd, pin.neutral(self.model))
        S = np.asarray(jd.S).ravel()  # motion subspace: (linear, angular)
        lin, ang = S[:3], S[3:]
        for revolute, axis, other in ((True, ang, lin), (False, lin, ang)):
            if np.allclose(other, 0.0, atol=1e-15) and abs(np.linalg.norm(axis) - 1.0) < 1e-12:
                return revolute, axis / np.linalg.norm(axis)
        return None

    def fill_tree(self, ws) -> bool:
        r"""The model's tree into a kernel workspace (``j_*``, ``f_*``, ``gravity``), for
        :func:`kernel.rigid_body_terms`; False (nothing written) unless every joint is 1-DOF
        revolute or prismatic."""
        if not self.tree_in_kernel:
            return False
        model = self.model
        for j in range(1, model.njoints):
            k = j - 1
            revolute, axis = self._joint_axis(j)
            ws.j_parent[k] = model.parents[j] - 1
            ws.j_q[k] = model.joints[j].idx_q
            ws.j_revolute[k] = int(revolute)
            ws.j_axis[k] = axis
            ws.j_place[k] = model.jointPlacements[j].homogeneous
            ws.j_mass[k] = model.inertias[j].mass
            ws.j_com[k] = model.inertias[j].lever
            ws.j_inertia[k] = model.inertias[j].inertia
            ws.j_armature[k] = model.armature[model.joints[j].idx_v]
        for f, fid in enumerate(self.frame_ids):
            frame = model.frames[fid]
            ws.f_parent[f] = frame.parentJoint - 1
            ws.f_place[f] = frame.placement.homogeneous
        ws.gravity[:] = model.gravity.linear
        return True

    def bound_arrays(self) -> dict[str, np.ndarray]:
        """The arrays a controller workspace views (its ``bound`` fields)."""
        return {
            "M": self.M,
            "C": self.C,
            "g": self.g,
            "Jw": self.Jw,
            "dJw": self.dJw,
            "T": self.T,
            "support": self.support,
            "J6": self.J6,
            "dJ6": self.dJ6,
        }

    def _check_coriolis_fills_jacobians(self) -> bool:
        """Whether computeCoriolisMatrix leaves data.J and data.dJ equal to what
        computeJointJacobiansTimeVariation gives (Pinocchio computes both in its forward pass): then
        the step needs one kinematic pass, not two (~4 µs). Checked once, at a generic state."""
        model = self.model
        rng = np.random.default_rng(0)
        q = pin.neutral(model) + rng.uniform(-0.5, 0.5, model.nq)
        dq = rng.standard_normal(model.nv)
        ref = model.createData()
        pin.computeJointJacobiansTimeVariation(model, ref, q, dq)
        pin.computeCoriolisMatrix(model, self.data, q, dq)
        return bool(np.array_equal(ref.J, self.data.J) and np.array_equal(ref.dJ, self.data.dJ))

    def update(self, q: np.ndarray, dq: np.ndarray, jacobians: bool = True, pinocchio: bool = True) -> None:
        """All terms at (q, q̇); with ``jacobians=False`` all but J6 and dJ6 (the caller computes them
        from ``Jw`` and ``dJw`` with :func:`kernel.frame_jacobians`, as :func:`kernel.step` does).
        ``pinocchio=False`` (a model with ``tree_in_kernel``): none of them — the caller's
        :func:`kernel.rigid_body_terms` writes M, C, g, Jw, dJw and T, one compiled pass instead of
        Pinocchio's calls; ``data`` is then not updated (see :meth:`ensure_placements`)."""
        self.q, self.dq = q, dq
        self.updates += 1
        self._data_at_q = pinocchio
        if not pinocchio:
            return
        model, data = self.model, self.data
        pin.computeCoriolisMatrix(model, data, q, dq)  # also: joint placements, data.J, data.dJ
        if not self._coriolis_fills_jacobians:
            pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        self._frames(True, dq, jacobians)
        M = pin.crba(model, data, q, *self._crba_args)
        if not self._full_M:
            self.M[:] = np.triu(M) + np.triu(M, 1).T
        pin.computeGeneralizedGravity(model, data, q)

    def ensure_placements(self) -> None:
        """Pinocchio's joint placements (``data.oMi``) at the last update's q, for callers of Pinocchio's
        frame functions after an update that left them to the kernel."""
        if not self._data_at_q:
            pin.forwardKinematics(self.model, self.data, self.q)
            self._data_at_q = True

    def _crba(self, q: np.ndarray) -> None:
        M = pin.crba(self.model, self.data, q, *self._crba_args)
        if not self._full_M:
            self.M[:] = np.triu(M) + np.triu(M, 1).T

    def update_kinematics(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Only frame poses, Jacobians and their time derivatives at (q, q̇) (no M, C, g)."""
        self.q, self.dq = q, dq
        self.updates += 1
        self._data_at_q = True
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        self._frames(True, dq)

    def update_position(self, q: np.ndarray) -> None:
        """Only M, frame poses and Jacobians at q (what the decomposition (8)–(18) needs)."""
        model, data = self.model, self.data
        self.q, self.dq = q, self._zeros
        self.updates += 1
        self._data_at_q = True
        pin.computeJointJacobians(model, data, q)
        self._frames(False)
        self._crba(q)

    def update_placements(self, q: np.ndarray) -> None:
        """Only joint and task-frame placements at q (forward kinematics; for drawing)."""
        self.q, self.dq = q, self._zeros
        self.updates += 1
        self._data_at_q = True
        pin.forwardKinematics(self.model, self.data, q)
        for k, fid in enumerate(self.frame_ids):
            self.T[k] = pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def _frames(self, with_dot: bool, dq: np.ndarray | None = None, jacobians: bool = True) -> None:
        model, data = self.model, self.data
        for k, fid in enumerate(self.frame_ids):  # only the task frames, one copy each
            self.T[k] = pin.updateFramePlacement(model, data, fid).homogeneous
        if self.mimic:
            lwa = pin.LOCAL_WORLD_ALIGNED
            for k, fid in enumerate(self.frame_ids):
                self.J6[k] = pin.getFrameJacobian(model, data, fid, lwa)
                if with_dot:
                    self.dJ6[k] = pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
            return
        if jacobians:
            kernel.frame_jacobians(
                self.Jw, self.dJw, self._zeros if dq is None else dq, self.p, self.support, self.J6, self.dJ6, with_dot
            )
