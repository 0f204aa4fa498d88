r"""The singularity-robust prioritized whole-body tracking and interaction controller.

Usage from your own loop::

    ctrl = Controller(pin_model, [PlatformPoseTask(...), TranslationTask(...), ..., PostureTask(...)])
    ctrl.set_reference("right_tcp_position", position=p, velocity=v, acceleration=a)
    tau, diag = ctrl.step(q, dq, t, f_ext={"right_tcp_position": f}, tau_ext=tau_ext)

``step`` evaluates the Pinocchio terms, the per-level decomposition (8), (13), (17), (18a)–(18b)
and the control law (21)–(24), (30) (see :mod:`srwbc_viz.control.kernel`), and returns the torque
with a typed diagnostics record. Tasks without a reference hold the pose of their first step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from srwbc_viz.control import kernel
from srwbc_viz.control.dynamics import RobotDynamics
from srwbc_viz.control.tasks import FrameTask, PostureTask, Task, make_task
from srwbc_viz.errors import InvalidTask, SrwbcError

__all__ = [
    "TRANSITION_MODES",
    "Controller",
    "ControllerParams",
    "Decomposition",
    "LevelDiagnostics",
    "StepDiagnostics",
    "StepResult",
]

TRANSITION_MODES = {"smooth": kernel.SMOOTH, "hard": kernel.HARD, "dls": kernel.DLS}
_EXACT_MU_STEP = 1e-6  # [s] central-difference step along q̇ for mu_mode = "exact"


@dataclass(frozen=True)
class ControllerParams:
    r"""Controller-wide parameters.

    Attributes:
        dt: Nominal control period [s] (the numerical derivative uses the actual time between steps).
        transition: "smooth" (17), "hard" (step truncation at δ) or "dls" (damped least squares).
        disable_factor: δ of a disabled task is multiplied by this (the paper: 50).
        fade_time: Duration of the δ ramp on enable/disable [s] (0: immediate).
        null_space_compliance: Use (30) for the last level (an n-DOF posture task).
        mu_mode: "numeric" (rate-limited backward difference of J̄^#) or "exact" (central difference
            along q̇: two extra decompositions per step; for validation and offline runs).
        mu_rate_limit: Slew-rate limit on each entry of the numerical d/dt J̄^# [1/s²] (Remark 2).
    """

    dt: float = 0.001
    transition: str = "smooth"
    disable_factor: float = 50.0
    fade_time: float = 1.0
    null_space_compliance: bool = False
    mu_mode: str = "numeric"
    mu_rate_limit: float = 20.0

    def __post_init__(self):
        if self.transition not in TRANSITION_MODES:
            raise SrwbcError(f"transition must be one of {', '.join(TRANSITION_MODES)}, got {self.transition!r}")
        if self.mu_mode not in ("numeric", "exact"):
            raise SrwbcError(f"mu_mode must be 'numeric' or 'exact', got {self.mu_mode!r}")
        if not (self.dt > 0 and self.disable_factor > 1 and self.fade_time >= 0 and self.mu_rate_limit > 0):
            raise SrwbcError("need dt > 0, disable_factor > 1, fade_time >= 0, mu_rate_limit > 0")


class Decomposition:
    r"""One evaluation of the per-level decomposition, with per-level accessors (copies).

    Level i (0-based) of the stacked arrays is ``off[i]:off[i+1]``; see :mod:`kernel`.
    """

    def __init__(self, off, J, M, L, Jsh, Ublk, sig, act, V, rank):
        self.off, self.J, self.M, self.L = off, J, M, L
        self.Jsharp_all, self.Ublk, self.sig, self.act, self.V_all, self.rank = Jsh, Ublk, sig, act, V, rank

    @property
    def levels(self) -> int:
        return len(self.off) - 1

    def _s(self, i: int) -> slice:
        return slice(self.off[i], self.off[i + 1])

    def Jbar(self, i: int) -> np.ndarray:
        """Shaped prioritized Jacobian J̄ᵢ = Uᵢ AΣ Vᵢᵀ Lᵀ (18a)."""
        k = self.rank[i]
        U, V = self.U(i), self.V(i)
        return (U * (self.activation(i)[:k] * self.sigma(i)[:k])) @ V.T @ self.L.T

    @property
    def Jbar_all(self) -> np.ndarray:
        """Stacked J̄ (Σm, n)."""
        return np.vstack([self.Jbar(i) for i in range(self.levels)])

    def Jsharp(self, i: int) -> np.ndarray:
        """Shaped WGI J̄ᵢ^# (18a)."""
        return self.Jsharp_all[:, self._s(i)]

    def task_jacobian(self, i: int) -> np.ndarray:
        return self.J[self._s(i)]

    def sigma(self, i: int) -> np.ndarray:
        return self.sig[self._s(i)]

    def activation(self, i: int) -> np.ndarray:
        return self.act[self._s(i)]

    def U(self, i: int) -> np.ndarray:
        s = self._s(i)
        return self.Ublk[s, s][:, : self.rank[i]]

    def V(self, i: int) -> np.ndarray:
        return self.V_all[:, self._s(i)][:, : self.rank[i]]

    def _retained(self, i: int):
        k = self.rank[i]
        keep = self.activation(i)[:k] > 0
        return self.U(i)[:, keep], self.sigma(i)[:k][keep]

    def Lambda(self, i: int) -> np.ndarray:
        """Λᵢ = Uᵢ Σᵢ⁻² Uᵢᵀ (13) over the retained directions (a > 0); = J̄ᵢ^#ᵀ M J̄ᵢ^# for A ∈ {0, 1}."""
        U, s = self._retained(i)
        return (U / (s * s)) @ U.T

    def Lambda_pinv(self, i: int) -> np.ndarray:
        """Λᵢ^# = Uᵢ Σᵢ² Uᵢᵀ (13) over the retained directions; = J̄ᵢ M⁻¹ J̄ᵢᵀ for A ∈ {0, 1}."""
        U, s = self._retained(i)
        return (U * (s * s)) @ U.T

    def N(self, i: int) -> np.ndarray:
        """Nᵢ = I − Σ_{j≤i} L Vⱼ Aⱼ Vⱼᵀ L⁻¹ (18b); N(-1) = N₀ = I."""
        n = self.L.shape[0]
        P = np.eye(n)
        for j in range(i + 1):
            V, a = self.V(j), self.activation(j)[: self.rank[j]]
            P -= (V * a) @ V.T
        return self.L @ P @ np.linalg.inv(self.L)


@dataclass(frozen=True)
class LevelDiagnostics:
    r"""One priority level after a step.

    Attributes:
        name, kind, dim: The task.
        enabled: Whether the task is enabled (its δ may still be fading).
        sigma: Singular values σᵢ,ₖ of (8), descending, 0 beyond the rank.
        activation: aᵢ(σᵢ,ₖ) (17).
        rank: Numerical rank of J̄ᵢ (σ > 1e-6 σ_max).
        threshold: Effective δᵢ (after enable/disable fading).
        width: Effective hᵢ.
        reflected_inertia_max: Largest eigenvalue 1/σ² of Λᵢ without truncation, over the rank
            [kg or kg m²] (inf when rank is 0).
        reflected_inertia_limit: 1/δᵢ², what the threshold allows.
        error: Task error x̃ᵢ.
    """

    name: str
    kind: str
    dim: int
    enabled: bool
    sigma: np.ndarray
    activation: np.ndarray
    rank: int
    threshold: float
    width: float
    reflected_inertia_max: float
    reflected_inertia_limit: float
    error: np.ndarray


@dataclass(slots=True)  # not frozen: a frozen dataclass costs ~3 µs to build, once per 1 ms step
class StepDiagnostics:
    """Everything a GUI, a log or a test reads after a step; arrays are stacked over levels (a fresh
    record each step: read it, don't modify it)."""

    t: float
    task_names: tuple[str, ...]
    kinds: tuple[str, ...]
    offsets: np.ndarray
    enabled: np.ndarray
    sigma: np.ndarray
    activation: np.ndarray
    rank: np.ndarray
    threshold: np.ndarray
    width: np.ndarray
    error: np.ndarray
    error_dot: np.ndarray
    task_force: np.ndarray = field(repr=False)

    @property
    def reflected_inertia_limit(self) -> np.ndarray:
        return 1.0 / self.threshold**2

    @property
    def reflected_inertia_max(self) -> np.ndarray:
        out = np.full(len(self.task_names), math.inf)
        for i in range(len(self.task_names)):
            if self.rank[i] > 0:
                out[i] = 1.0 / self.sigma[self.offsets[i] + self.rank[i] - 1] ** 2
        return out

    def level(self, i: int) -> LevelDiagnostics:
        s = slice(self.offsets[i], self.offsets[i + 1])
        return LevelDiagnostics(
            self.task_names[i], self.kinds[i], s.stop - s.start, bool(self.enabled[i]), self.sigma[s],
            self.activation[s], int(self.rank[i]), float(self.threshold[i]), float(self.width[i]),
            float(self.reflected_inertia_max[i]), float(self.reflected_inertia_limit[i]), self.error[s])

    @property
    def levels(self) -> tuple[LevelDiagnostics, ...]:
        return tuple(self.level(i) for i in range(len(self.task_names)))


class StepResult(NamedTuple):
    tau: np.ndarray
    diagnostics: StepDiagnostics


def _smoothstep(u: float) -> float:
    """C² ramp 0 → 1 on [0, 1] (same quintic as (17))."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


class Controller:
    r"""The controller of the paper on any fixed-base Pinocchio model with revolute/prismatic joints.

    Args:
        model: Pinocchio model; set ``model.armature`` to the rotor inertias the plant has.
        tasks: The hierarchy, highest priority first.
        params: Controller-wide parameters.
    """

    def __init__(self, model: pin.Model, tasks: Sequence[Task], params: ControllerParams | None = None):
        self.params = params or ControllerParams()
        self.model = model
        self.tasks = tuple(tasks)
        if not self.tasks:
            raise InvalidTask("the hierarchy needs at least one task")
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise InvalidTask(f"task names must be unique, got {names}")
        frames = list(dict.fromkeys(t.frame for t in self.tasks if isinstance(t, FrameTask)))
        self.dyn = RobotDynamics(model, frames)
        self._aux = RobotDynamics(model, frames)  # for decompositions at other configurations
        slots = {f: k for k, f in enumerate(frames)}
        for t in self.tasks:
            t.bind(model, slots)
            if t.dim > model.nv:  # the kernels' per-level scratch is n × n
                raise InvalidTask(f"task {t.name!r} has {t.dim} coordinates, more than the robot's {model.nv} joints")
        self.n = model.nv
        self.task_names = tuple(names)
        self.kinds = tuple(t.kind for t in self.tasks)
        self.offsets = np.concatenate([[0], np.cumsum([t.dim for t in self.tasks])]).astype(np.int64)
        self._by_name = {t.name: i for i, t in enumerate(self.tasks)}
        if self.params.null_space_compliance:
            last = self.tasks[-1]
            if not (isinstance(last, PostureTask) and last.covers_all_joints):
                raise InvalidTask("null-space compliance (30) needs an n-DOF posture task on the lowest level")
        self._alloc()
        self._mode = TRANSITION_MODES[self.params.transition]
        r = len(self.tasks)
        self._fade_s = np.array([0.0 if t.enabled else 1.0 for t in self.tasks])
        self._fade_from = self._fade_s.copy()
        self._fade_to = self._fade_s.copy()
        self._fade_t0 = np.full(r, math.nan)
        self._thresholds_dirty = True
        self._fading = False
        self._update_thresholds(0.0)
        self._t_prev: float | None = None
        self._missing_references = True

    @classmethod
    def from_config(cls, model: pin.Model, config) -> Controller:
        """Build from a :class:`srwbc_viz.config.ControllerConfig` (or anything with its attributes)."""
        tasks = []
        for tc in config.tasks:
            common = dict(name=tc.name, stiffness=list(tc.stiffness), damping=list(tc.damping),
                          max_reflected_inertia=tc.max_reflected_inertia,
                          activation_width_ratio=tc.activation_width_ratio,
                          impedance_only=tc.impedance_only, enabled=tc.enabled)
            if tc.kind == "posture":
                tasks.append(make_task("posture", joints=list(tc.joints), **common))
            else:
                tasks.append(make_task(tc.kind, frame=tc.frame, **common))
        params = ControllerParams(dt=config.dt, transition=config.transition, disable_factor=config.disable_factor,
                                  fade_time=config.fade_time, null_space_compliance=config.null_space_compliance,
                                  mu_mode=config.mu_mode, mu_rate_limit=config.mu_rate_limit)
        return cls(model, tasks, params)

    # ------------------------------------------------------------------------------------ buffers
    def _alloc(self) -> None:
        n, msum, r = self.n, int(self.offsets[-1]), len(self.tasks)
        self.msum = msum
        frame_tasks = [i for i, t in enumerate(self.tasks) if isinstance(t, FrameTask)]
        rows = sum(self.tasks[i].dim for i in frame_tasks)
        # The per-step arrays are views of one float and one int buffer (kernel.workspace), so that a step
        # is one compiled call; what a step reports (σ, a, x̃, ẋ̃, F, δ, h, τ) is their contiguous head
        # (one copy per step for the diagnostics).
        self._ws, self._wi, w = kernel.workspace(n, msum, r, rows)
        reported = kernel.WS_FLOAT[:kernel.WS_REPORTED]
        self._out = self._ws[:sum(w[k].size for k in reported)]
        self._out_slices, start = {}, 0
        for key in reported:
            self._out_slices[key] = slice(start, start + w[key].size)
            start += w[key].size
        w["off"][:] = self.offsets
        self.offsets = w["off"]
        self._J, self._Jdot, self._xerr = w["J"], w["Jdot"], w["xerr"]
        self._J_ref = np.zeros((msum, n))  # at the reference configuration
        self._Jdot_ref = np.zeros((msum, n))
        self._xd_des, self._xdd_des = w["xd_des"], w["xdd_des"]
        self._Kbar, self._Dbar = w["Kbar"], w["Dbar"]
        self._views = []
        for i, t in enumerate(self.tasks):
            s = slice(self.offsets[i], self.offsets[i + 1])
            self._views.append((self._J[s], self._Jdot[s], self._xerr[s]))
            self._Kbar[s, s] = t.stiffness
            self._Dbar[s, s] = t.damping
            if isinstance(t, PostureTask):  # constant Jacobian: fill once
                t.jacobian(None, self._J[s])
                t.jacobian(None, self._J_ref[s])
        self._frame_dst, self._frame_src = w["frame_dst"], w["frame_src"]
        self._frame_dst[:] = [self.offsets[i] + k for i in frame_tasks for k in range(self.tasks[i].dim)]
        self._frame_src[:] = [6 * self.tasks[i].slot + row for i in frame_tasks for row in self.tasks[i].rows]
        self._custom = [i for i, t in enumerate(self.tasks) if not isinstance(t, FrameTask | PostureTask)]
        # fused task errors (kernel.task_errors) for the built-in kinds
        self._kind, self._slot, self._qidx = w["kind"], w["slot"], w["qidx"]
        self._kind[:] = [t.kernel_kind for t in self.tasks]
        self._slot[:] = [t.slot if isinstance(t, FrameTask) else -1 for t in self.tasks]
        for i, t in enumerate(self.tasks):
            if isinstance(t, PostureTask):
                self._qidx[self.offsets[i]:self.offsets[i + 1]] = t.index
        self._ref_vec, self._ref_rot = w["ref_vec"], w["ref_rot"]
        self._ref_rot[:] = np.eye(3)
        self._custom_errors = [i for i, t in enumerate(self.tasks) if t.kernel_kind == kernel.KIND_OTHER]
        # one call per step (kernel.step) unless Python code of custom tasks runs in between
        self._fusable = not (self._custom or self._custom_errors)
        self._ff_on, self._dyn_on = w["ff_on"], w["dyn_on"]
        self._ff_on[:] = [not t.impedance_only for t in self.tasks]
        self._dyn_on[:] = self._ff_on
        self._delta, self._width = w["delta"], w["width"]
        self._L, self._Linv = w["L"], w["Linv"]
        self._Jsh, self._Jsh_prev, self._Jsh_dot = w["Jsh"], w["Jsh_prev"], w["Jsh_dot"]
        self._Ublk, self._V, self._sig, self._act, self._rank = w["Ublk"], w["V"], w["sig"], w["act"], w["rank"]
        self._Rwarm = w["Rwarm"]  # warm start of the per-level SVDs
        self._Rwarm[:] = np.eye(msum)
        self._identity = w["identity"]  # levels with Jᵢ = I
        self._identity[:] = [isinstance(t, PostureTask) and np.array_equal(t.index, np.arange(n)) for t in self.tasks]
        self._tau, self._F, self._xdt = w["tau"], w["F"], w["xdt"]
        self._enabled = np.array([t.enabled for t in self.tasks])
        self._zeros_m = np.zeros(msum)
        self._zeros_n = np.zeros(n)

    # ------------------------------------------------------------------------------------ commands
    def index(self, task: str | int) -> int:
        if isinstance(task, int | np.integer):
            if not 0 <= task < len(self.tasks):
                raise InvalidTask(f"task index {task} out of range 0..{len(self.tasks) - 1}")
            return int(task)
        try:
            return self._by_name[task]
        except KeyError:
            raise InvalidTask(f"unknown task {task!r}; tasks: {', '.join(self.task_names)}") from None

    def task(self, task: str | int) -> Task:
        return self.tasks[self.index(task)]

    def set_reference(self, task: str | int, position, velocity=None, acceleration=None, *,
                      validate: bool = True) -> None:
        """Set x_des, ẋ_des, ẍ_des of a task (velocity and acceleration default to zero).

        ``validate=False`` skips the shape and rotation checks, for trusted callers that set every
        task's reference at 1 kHz (e.g. from forward kinematics of a joint trajectory).
        """
        i = self.index(task) if validate else task
        t = self.tasks[i]
        s = slice(self.offsets[i], self.offsets[i + 1])
        if validate or t.reference is None:
            t.reference = t.make_reference(position, velocity, acceleration)
            self._xd_des[s] = t.reference.velocity
            self._xdd_des[s] = t.reference.acceleration
        else:
            t.reference.position = position
            self._xd_des[s] = 0.0 if velocity is None else velocity
            self._xdd_des[s] = 0.0 if acceleration is None else acceleration
        t.reference.velocity = self._xd_des[s]
        t.reference.acceleration = self._xdd_des[s]
        self._pack_position(i, s, t.reference.position)

    def _pack_position(self, i: int, s: slice, position: np.ndarray) -> None:
        if self.tasks[i].kernel_kind == kernel.KIND_ROTATION:
            self._ref_rot[i] = position
        elif self.tasks[i].kernel_kind != kernel.KIND_OTHER:
            self._ref_vec[s] = position

    def set_references_from_configuration(self, q_ref, dq_ref, ddq_ref) -> None:
        r"""Every task's reference from one sample of a joint-space trajectory, by forward kinematics
        (as the paper does, Section V): x_des = f(q_ref), ẋ_des = J q̇_ref, ẍ_des = J q̈_ref + J̇ q̇_ref;
        the posture task's is q_ref itself. The references are therefore mutually compatible."""
        aux = self._aux
        aux.update_kinematics(q_ref, dq_ref)
        J, Jd = self._J_ref, self._Jdot_ref
        self._fill(aux, J, Jd)
        np.matmul(J, dq_ref, out=self._xd_des)
        np.matmul(J, ddq_ref, out=self._xdd_des)
        self._xdd_des += Jd @ dq_ref
        for i, task in enumerate(self.tasks):
            s = slice(self.offsets[i], self.offsets[i + 1])
            position = task.current(aux, q_ref)
            if task.reference is None:
                task.reference = task.make_reference(position, self._xd_des[s], self._xdd_des[s])
            else:
                task.reference.position = position
            task.reference.velocity = self._xd_des[s]
            task.reference.acceleration = self._xdd_des[s]
            self._pack_position(i, s, position)

    def set_enabled(self, task: str | int, enabled: bool) -> None:
        """Enable or disable a task by fading its threshold (δ ↔ δ·disable_factor) over fade_time.

        The hierarchy is unchanged; a disabled task's directions pass to the lower levels.
        """
        i = self.index(task)
        self.tasks[i].enabled = bool(enabled)
        self._enabled[i] = bool(enabled)
        self._fade_from[i] = self._fade_s[i]
        self._fade_to[i] = 0.0 if enabled else 1.0
        self._fade_t0[i] = math.nan  # starts at the next step
        self._fading = True

    def set_max_reflected_inertia(self, task: str | int, value: float) -> None:
        """Threshold in physical units: δ = 1/sqrt(value) [kg or kg m²]."""
        t = self.task(task)
        if not (value > 0 and math.isfinite(value)):
            raise InvalidTask(f"max_reflected_inertia must be > 0, got {value}")
        t.max_reflected_inertia = float(value)
        self._thresholds_dirty = True

    def set_activation_width_ratio(self, task: str | int, ratio: float) -> None:
        """h/δ of the activation (17), 0 < ratio < 1."""
        if not 0 < ratio < 1:
            raise InvalidTask(f"activation_width_ratio must be in (0, 1), got {ratio}")
        self.task(task).activation_width_ratio = float(ratio)
        self._thresholds_dirty = True

    def set_gains(self, task: str | int, stiffness=None, damping=None) -> None:
        """Replace K̄ᵢ and/or D̄ᵢ (m numbers or an m×m matrix)."""
        i = self.index(task)
        t = self.tasks[i]
        s = slice(self.offsets[i], self.offsets[i + 1])
        if stiffness is not None:
            t.stiffness = t._gain_matrix(stiffness, "stiffness")
            self._Kbar[s, s] = t.stiffness
        if damping is not None:
            t.damping = t._gain_matrix(damping, "damping")
            self._Dbar[s, s] = t.damping

    def set_transition(self, mode: str) -> None:
        """Switch between "smooth", "hard" and "dls" while running."""
        if mode not in TRANSITION_MODES:
            raise SrwbcError(f"transition must be one of {', '.join(TRANSITION_MODES)}, got {mode!r}")
        self._mode = TRANSITION_MODES[mode]
        self.params = replace(self.params, transition=mode)

    def set_null_space_compliance(self, on: bool) -> None:
        if on and not (isinstance(self.tasks[-1], PostureTask) and self.tasks[-1].covers_all_joints):
            raise InvalidTask("null-space compliance (30) needs an n-DOF posture task on the lowest level")
        self.params = replace(self.params, null_space_compliance=bool(on))

    def reset(self) -> None:
        """Forget the history (numerical derivative) and finish any fading immediately."""
        self._t_prev = None
        self._fade_s[:] = self._fade_to
        self._fade_from[:] = self._fade_to
        self._fade_t0[:] = -math.inf
        self._thresholds_dirty = True

    # ------------------------------------------------------------------------------------ stepping
    def _update_thresholds(self, t: float) -> None:
        """Effective δᵢ = δᵢ·disable_factor^sᵢ(t) and hᵢ = ratio·δᵢ, sᵢ ramping 0 ↔ 1 on enable/disable."""
        if not (self._thresholds_dirty or self._fading):
            return
        fading = self._fade_s != self._fade_to
        T = self.params.fade_time
        for i in np.flatnonzero(fading):
            if math.isnan(self._fade_t0[i]):
                self._fade_t0[i] = t
            u = 1.0 if T <= 0 else (t - self._fade_t0[i]) / T
            s = self._fade_from[i] + (self._fade_to[i] - self._fade_from[i]) * _smoothstep(u)
            self._fade_s[i] = self._fade_to[i] if u >= 1.0 else s
        for i, task in enumerate(self.tasks):
            delta = task.threshold * self.params.disable_factor ** self._fade_s[i]
            self._delta[i] = delta
            self._width[i] = task.activation_width_ratio * delta
        self._thresholds_dirty = False
        self._fading = bool(np.any(self._fade_s != self._fade_to))

    def _fill(self, dyn: RobotDynamics, J: np.ndarray, Jdot: np.ndarray | None) -> None:
        """Task Jacobians (and J̇) of the variable tasks into the stacked arrays."""
        if len(self._frame_dst):
            kernel.gather_rows(dyn.J6, dyn.dJ6, self._frame_src, self._frame_dst, J, J if Jdot is None else Jdot,
                               Jdot is not None)
        for i in self._custom:
            s = slice(self.offsets[i], self.offsets[i + 1])
            self.tasks[i].jacobian(dyn, J[s])
            if Jdot is not None:
                self.tasks[i].jacobian_dot(dyn, Jdot[s])

    def step(self, q, dq, t: float, f_ext=None, tau_ext=None) -> StepResult:
        r"""One control step: τ of (21) at state (q, q̇) and time t [s].

        Args:
            q, dq: Joint positions and velocities (n,).
            t: Time [s]; drives the enable/disable fades and the numerical derivative.
            f_ext: External forces collocated to the tasks, F^ext_ẋᵢ (Assumption 3): a stacked
                (Σm,) array or a mapping task name → (mᵢ,). World axes; for rotation tasks the
                torque, for platform tasks (Fx, Fy, Tz). With null-space compliance the last level's
                entry is replaced by (30).
            tau_ext: External joint torques τ^ext (n,) (e.g. Σ Jᵀ wrench over all contacts).
        """
        q = np.ascontiguousarray(q, dtype=float)
        dq = np.ascontiguousarray(dq, dtype=float)
        if q.shape != (self.n,) or dq.shape != (self.n,):
            raise SrwbcError(f"q and dq must have shape ({self.n},), got {q.shape} and {dq.shape}")
        dyn = self.dyn
        self._dq_last = dq
        fused = self._fusable and self.params.mu_mode == "numeric"
        dyn.update(q, dq, jacobians=not fused)
        if fused:  # the same computation as below, in one compiled call (kernel.step)
            if self._missing_references:
                self._hold_current_pose(q)
            self._update_thresholds(t)
            dt, history = self._derivative_step(t)
            kernel.step(self._ws, self._wi, dyn.M, dyn.C, dyn.g, dyn.Jw, dyn.dJw, q, dq, dyn.T, dyn.support, dyn.J6,
                        dyn.dJ6, self._stack_fext(f_ext), self._joint_torque(tau_ext), self._mode, dt,
                        self.params.mu_rate_limit, history, self.params.null_space_compliance)
        else:
            self._step_parts(q, dq, t, f_ext, tau_ext)
        self._t_prev = t
        buf = self._out.copy()
        sl = self._out_slices
        diag = StepDiagnostics(
            t, self.task_names, self.kinds, self.offsets, self._enabled.copy(), buf[sl["sig"]], buf[sl["act"]],
            self._rank.copy(), buf[sl["delta"]], buf[sl["width"]], buf[sl["xerr"]], buf[sl["xdt"]], buf[sl["F"]])
        return StepResult(buf[sl["tau"]], diag)

    def _step_parts(self, q, dq, t, f_ext, tau_ext) -> None:
        """The step kernel by kernel, with the Python of custom tasks in between (see kernel.step)."""
        dyn = self.dyn
        self._fill(dyn, self._J, self._Jdot)
        if self._missing_references:
            self._hold_current_pose(q)
        kernel.task_errors(self._kind, self._slot, self.offsets, dyn.R, dyn.p, q, self._qidx, self._ref_vec,
                           self._ref_rot, self._xerr)
        for i in self._custom_errors:
            self.tasks[i].error(dyn, q, self._views[i][2])
        self._update_thresholds(t)
        kernel.decompose(dyn.M, self._J, self.offsets, self._delta, self._width, self._mode, self._L,
                         self._Linv, self._Jsh, self._Ublk, self._sig, self._act, self._V,
                         self._rank, self._Rwarm, self._identity)
        if self.params.mu_mode == "exact":
            self._Jsh_dot[:] = self.jsharp_derivative_exact(q, dq)
        else:
            dt, history = self._derivative_step(t)
            kernel.differentiate_jsharp(self._Jsh, self._Jsh_prev, self._Jsh_dot, dt, self.params.mu_rate_limit,
                                        history)
        fx = self._stack_fext(f_ext)
        tx = self._joint_torque(tau_ext)
        kernel.control_law(dyn.M, dyn.C, dyn.g, self._J, self._Jdot, self.offsets, self._L, self._V, self._Jsh,
                           self._Jsh_dot, self._Ublk, self._sig, self._act, dq, self._xerr, self._xd_des,
                           self._xdd_des, self._Kbar, self._Dbar, self._ff_on, self._dyn_on, fx, tx,
                           self.params.null_space_compliance, self._tau, self._F, self._xdt)

    def _hold_current_pose(self, q) -> None:
        """Tasks without a reference get the current pose (frame poses and q of this step)."""
        for i, task in enumerate(self.tasks):
            if task.reference is None:
                self.set_reference(i, task.current(self.dyn, q))
        self._missing_references = False

    def _derivative_step(self, t: float) -> tuple[float, bool]:
        """(dt, history) of the numerical derivative: no history on the first step or after a gap."""
        dt = (t - self._t_prev) if self._t_prev is not None else 0.0
        history = 0.0 < dt <= 10.0 * self.params.dt
        return (dt if history else 1.0), history

    def _joint_torque(self, tau_ext) -> np.ndarray:
        if tau_ext is None:
            return self._zeros_n
        arr = np.ascontiguousarray(tau_ext, dtype=float)
        if arr.shape != (self.n,):
            raise SrwbcError(f"tau_ext must have shape ({self.n},), got {arr.shape}")
        return arr

    def _stack_fext(self, f_ext) -> np.ndarray:
        if f_ext is None:
            return self._zeros_m
        if isinstance(f_ext, Mapping):
            out = np.zeros(self.msum)
            for name, value in f_ext.items():
                i = self.index(name)
                out[self.offsets[i]:self.offsets[i + 1]] = value
            return out
        arr = np.ascontiguousarray(f_ext, dtype=float)
        if arr.shape != (self.msum,):
            raise SrwbcError(f"f_ext must have shape ({self.msum},) or be a mapping task -> force")
        return arr

    def forward_dynamics(self, tau, tau_ext=None) -> np.ndarray:
        r"""q̈ = M⁻¹(τ + τ^ext − C q̇ − g) of the model at the last step's state (reuses its M = L Lᵀ)."""
        total = np.asarray(tau, dtype=float) if tau_ext is None else np.asarray(tau, dtype=float) + tau_ext
        out = np.empty(self.n)
        kernel.forward_dynamics(self._L, self.dyn.C, self.dyn.g, self._dq_last, total, out)
        return out

    # ---------------------------------------------------------------------------- introspection
    def decomposition(self) -> Decomposition:
        """The decomposition of the last step (copies)."""
        return Decomposition(self.offsets, self._J.copy(), self.dyn.M.copy(), self._L.copy(), self._Jsh.copy(),
                             self._Ublk.copy(), self._sig.copy(), self._act.copy(),
                             self._V.copy(), self._rank.copy())

    def decompose_at(self, q) -> Decomposition:
        """The decomposition at configuration q with the current thresholds (does not touch the state)."""
        q = np.asarray(q, dtype=float)
        aux = self._aux
        aux.update_position(q)
        J = self._J.copy()
        self._fill(aux, J, None)
        n, msum, r = self.n, self.msum, len(self.tasks)
        out = dict(L=np.zeros((n, n)), Linv=np.zeros((n, n)), Jsh=np.zeros((n, msum)),
                   Ublk=np.zeros((msum, msum)), sig=np.zeros(msum), act=np.zeros(msum), V=np.zeros((n, msum)),
                   rank=np.zeros(r, dtype=np.int64))
        kernel.decompose(aux.M, J, self.offsets, self._delta, self._width, self._mode, out["L"], out["Linv"],
                         out["Jsh"], out["Ublk"], out["sig"], out["act"], out["V"], out["rank"],
                         np.eye(msum), self._identity)
        return Decomposition(self.offsets, J, aux.M.copy(), out["L"], out["Jsh"], out["Ublk"],
                             out["sig"], out["act"], out["V"], out["rank"])

    def jsharp_derivative_exact(self, q, dq, h: float = _EXACT_MU_STEP) -> np.ndarray:
        r"""d/dt J̄^# along q̇ by central differences of the decomposition (thresholds held fixed)."""
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        plus = self.decompose_at(q + h * dq).Jsharp_all
        minus = self.decompose_at(q - h * dq).Jsharp_all
        return (plus - minus) / (2.0 * h)
