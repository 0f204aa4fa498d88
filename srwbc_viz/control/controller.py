r"""The singularity-robust prioritized whole-body tracking and interaction controller.

Usage from your own loop::

    ctrl = Controller(pin_model, [PlatformPoseTask(...), TranslationTask(...), ..., PostureTask(...)])
    ctrl.set_reference("right_tcp_position", position=p, velocity=v, acceleration=a)
    tau, diag = ctrl.step(q, dq, t, f_ext={"right_tcp_position": f}, tau_ext=tau_ext)

``step`` evaluates the Pinocchio terms, the per-level decomposition (8), (13), (17), (18a)–(18b)
and the control law (21)–(24), (30) (see :mod:`srwbc_viz.control.kernel`), and returns the torque
with a typed diagnostics record. Tasks without a reference hold the pose of their first step.

The controller is a small API over separate parts: the :class:`~srwbc_viz.control.hierarchy.Hierarchy`
(levels and their layout), the :class:`~srwbc_viz.control.schedule.ThresholdSchedule` (δ, h and the
enable/disable fades), the :class:`~srwbc_viz.control.references.References`, the kernels' workspace,
and the diagnostics (:mod:`srwbc_viz.control.diagnostics`).
"""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
import pinocchio as pin

from srwbc_viz.control import kernel
from srwbc_viz.control.diagnostics import Decomposition, StepDiagnostics, StepResult
from srwbc_viz.control.dynamics import RobotDynamics, link_frame
from srwbc_viz.control.hierarchy import Hierarchy
from srwbc_viz.control.params import CONTROLLER_PARAMETERS, ControllerParams
from srwbc_viz.control.references import References
from srwbc_viz.control.schedule import ThresholdSchedule
from srwbc_viz.control.tasks import AppliedWrench, Reference, Task, TaskSpec
from srwbc_viz.control.transitions import code_of
from srwbc_viz.errors import InvalidParameter, InvalidTask, SrwbcError

__all__ = ["Controller"]
_KERNELS_LOADED = False  # see Controller._load_kernels
_EXACT_MU_STEP = 1e-6  # [s] central-difference step along q̇ for mu_mode = "exact"


class Controller:
    r"""The controller of the paper on any fixed-base Pinocchio model with revolute/prismatic joints.

    Args:
        model: Pinocchio model; set ``model.armature`` to the rotor inertias the plant has.
        tasks: The hierarchy, highest priority first: :class:`~srwbc_viz.control.tasks.Task` objects or
            their :class:`~srwbc_viz.control.tasks.TaskSpec`.
        params: Controller-wide parameters.
        effort: Per-joint torque limits [N m or N] for ``params.torque_limits``: (n,) in the order of
            q̇, or joint name → value (the others: the model's). Default: the model's ``effortLimit``.
            0 or inf: unlimited; ``params.torque_limited_joints`` picks the joints that are limited.
        geometry: The robot's collision shapes and pairs (a ``pinocchio.GeometryModel`` on ``model``) for the
            levels that need them (``self_collision``) and were not given their own.

    Attributes:
        fused: Run a step as one compiled call where possible (default). False runs the kernels one by
            one (the same computation; for comparisons and tests).
        kernel_tree: Compute M, C, g, the joints' Jacobians and the task frames' placements inside that
            call (default, where every joint is 1-DOF revolute or prismatic and Python does not need
            them first); False: Pinocchio's calls (the same values; for comparisons and tests).
    """

    def __init__(
        self,
        model: pin.Model,
        tasks: Sequence[Task | TaskSpec],
        params: ControllerParams | None = None,
        *,
        effort: Sequence[float] | Mapping[str, float] | None = None,
        geometry: pin.GeometryModel | None = None,
    ):
        self.params = params or ControllerParams()
        self.model = model
        self.hierarchy = Hierarchy(model, [Task.from_spec(t) if isinstance(t, TaskSpec) else t for t in tasks])
        h = self.hierarchy
        for t in h.tasks:
            if t.needs_geometry and geometry is not None and getattr(t, "geometry", None) is None:
                t.use_geometry(geometry)
        self.dyn = RobotDynamics(model, h.frames)
        self._aux = RobotDynamics(model, h.frames)  # for decompositions and references at other states
        h.bind(model, {f: k for k, f in enumerate(h.frames)})
        if self.params.null_space_compliance and not h.ends_with_full_posture:
            raise InvalidTask("null-space compliance (30) needs an n-DOF posture task on the lowest level")
        self.n = model.nv
        self.msum = h.msum
        dims = (self.n, h.msum, len(h), len(h.frames), h.frame_rows)
        self.workspace = kernel.Workspace(*dims, self.dyn.bound_arrays())
        self._aux_ws = kernel.Workspace(*dims, self._aux.bound_arrays())
        ws = self.workspace
        h.fill_layout(ws)
        h.fill_layout(self._aux_ws)
        self.kernel_tree = self.dyn.fill_tree(ws)
        self._aux.fill_tree(self._aux_ws)
        ws.frames_given[0] = self._aux_ws.frames_given[0] = self.dyn.mimic
        self.offsets = ws.off
        for i, t in enumerate(h.tasks):
            s = h.block(i)
            ws.Kbar[s, s] = t.spec.matrix("stiffness")
            ws.Dbar[s, s] = t.spec.matrix("damping")
            self._mark_diagonal_gains(i)
        ws.Rwarm[:] = np.eye(h.msum)
        self._effort = self._effort_vector(effort)
        self.set_torque_limits(self.params.torque_limits)
        self.schedule = ThresholdSchedule([t.spec for t in h.tasks], self.params, ws.delta, ws.width)
        self.references = References(h.tasks, ws.off, ws)
        self._report_slices = tuple(ws.slices[name] for name in kernel.REPORTED)
        self._tau_slice = ws.slices["tau"]
        self._mode = code_of(self.params.transition)
        self._link_frame = {f.name: link_frame(model, f.name) for f in model.frames}
        self._t_prev: float | None = None
        self._forces_set = False
        self._dq_last = np.zeros(self.n)
        self.fused = True
        self._load_kernels()

    def _load_kernels(self) -> None:
        """Load (or compile) every kernel entry point once per process, always in the same order.

        The entry points are compiled (and cached) separately, each with its own copy of the functions it
        calls; the copy loaded first in a process is the one every later entry point links to. With the
        kernels' fast-math flags two copies can differ in the last bits, so a process that called, say,
        ``decompose_at`` before its first step computed torques 1e-12 apart from one that did not. Called on
        the scratch workspace at the neutral configuration; the controller's state is not touched."""
        global _KERNELS_LOADED
        if _KERNELS_LOADED:
            return
        ws, aux = self._aux_ws, self._aux
        q, dq = pin.neutral(self.model), np.zeros(self.n)
        aux.update(q, dq)
        w = ws.struct
        kernel.gather_rows(w, True)
        kernel.task_errors(w, q)
        kernel.limit_rows(w, q, dq, True)
        kernel.decompose(w, self._mode)
        kernel.differentiate_jsharp(w, 1.0, self.params.mu_rate_limit, False)
        kernel.control_law(w, dq, False)
        kernel.forward_dynamics(ws.L, aux.C, aux.g, dq, np.zeros(self.n), np.empty(self.n))
        kernel.step(w, q, dq, self._mode, 1.0, self.params.mu_rate_limit, False, False, False)
        if self.kernel_tree:  # (an entry point of its own only in tests; its tree is filled only then)
            kernel.rigid_body_terms(w, q, dq)
        ws.Rwarm[:] = np.eye(self.msum)
        _KERNELS_LOADED = True

    @classmethod
    def from_config(
        cls, model: pin.Model, config, effort=None, geometry: pin.GeometryModel | None = None
    ) -> Controller:
        """Build from a :class:`srwbc_viz.config.ControllerConfig` (its ``params`` and task specs); ``effort``
        and ``geometry`` as in the constructor (default effort: the model's ``effortLimit``)."""
        return cls(model, config.tasks, config.params, effort=effort, geometry=geometry)

    # ------------------------------------------------------------------------------------ the hierarchy
    @property
    def tasks(self) -> tuple[Task, ...]:
        return self.hierarchy.tasks

    @property
    def task_names(self) -> tuple[str, ...]:
        return self.hierarchy.names

    @property
    def kinds(self) -> tuple[str, ...]:
        return self.hierarchy.kinds

    def index(self, task: str | int) -> int:
        return self.hierarchy.index(task)

    def task(self, task: str | int) -> Task:
        return self.hierarchy.tasks[self.index(task)]

    # ------------------------------------------------------------------------------------ settings
    def set_reference(
        self, task: str | int, position, velocity=None, acceleration=None, *, validate: bool = True
    ) -> None:
        """Set x_des, ẋ_des, ẍ_des of a task (velocity and acceleration default to zero).

        ``validate=False`` skips the shape and rotation checks, for trusted callers that set every
        task's reference at 1 kHz (e.g. from forward kinematics of a joint trajectory); ``task`` must
        then be a level index.
        """
        self.references.set(self.index(task) if validate else task, position, velocity, acceleration, validate=validate)

    def reference(self, task: str | int) -> Reference | None:
        """The task's current reference (None before the first step if none was set)."""
        return self.references[self.index(task)]

    def set_references_from_configuration(self, q_ref, dq_ref, ddq_ref) -> None:
        r"""Every task's reference from one sample of a joint-space trajectory, by forward kinematics
        (as the paper does, Section V): x_des = f(q_ref), ẋ_des = J q̇_ref, ẍ_des = J q̈_ref + J̇ q̇_ref;
        the posture task's is q_ref itself. The references are therefore mutually compatible."""
        aux, ws = self._aux, self._aux_ws
        aux.update_kinematics(q_ref, dq_ref)
        self._python_rows(aux, ws, with_dot=True)
        self.references.from_configuration(aux, ws.J, ws.Jdot, q_ref, dq_ref, ddq_ref)

    def set_enabled(self, task: str | int, enabled: bool) -> None:
        """Enable or disable a task by fading its threshold (δ ↔ δ·disable_factor) over fade_time.

        The hierarchy is unchanged; a disabled task's directions pass to the lower levels.
        """
        self.schedule.set_enabled(self.index(task), bool(enabled))

    def enabled(self, task: str | int) -> bool:
        return bool(self.schedule.enabled[self.index(task)])

    def set_max_reflected_inertia(self, task: str | int, value: float) -> None:
        """Threshold in physical units: δ = 1/sqrt(value) [kg or kg m²]."""
        i = self.index(task)
        try:
            self.schedule.set_max_reflected_inertia(i, value)
        except InvalidParameter as exc:
            raise exc.within(f"task {self.task_names[i]!r}") from None

    def max_reflected_inertia(self, task: str | int) -> float:
        """The task's limit on its reflected mass or inertia [kg or kg m²] (before any disable fade)."""
        return float(self.schedule.max_reflected_inertia[self.index(task)])

    def set_activation_width_ratio(self, task: str | int, ratio: float) -> None:
        """h/δ of the activation (17), 0 < ratio < 1."""
        i = self.index(task)
        try:
            self.schedule.set_activation_width_ratio(i, ratio)
        except InvalidParameter as exc:
            raise exc.within(f"task {self.task_names[i]!r}") from None

    def activation_width_ratio(self, task: str | int) -> float:
        return float(self.schedule.activation_width_ratio[self.index(task)])

    def set_gains(self, task: str | int, stiffness=None, damping=None) -> None:
        """Replace K̄ᵢ and/or D̄ᵢ (m numbers or an m×m matrix)."""
        i = self.index(task)
        t, s, ws = self.tasks[i], self.hierarchy.block(i), self.workspace
        try:  # both validated before either is written: a rejected pair changes nothing
            new = [
                (target, replace(t.spec, **{key: t.gain(value, key, t.dim, t.spec.options)}).matrix(key))
                for key, value, target in (("stiffness", stiffness, ws.Kbar), ("damping", damping, ws.Dbar))
                if value is not None
            ]
        except InvalidParameter as exc:
            raise exc.within(f"task {t.name!r}") from None
        for target, matrix in new:
            target[s, s] = matrix
        self._mark_diagonal_gains(i)

    def _mark_diagonal_gains(self, i: int) -> None:
        ws, s = self.workspace, self.hierarchy.block(i)
        K, D = ws.Kbar[s, s], ws.Dbar[s, s]
        ws.diag_gains[i] = int(
            np.count_nonzero(K - np.diag(np.diag(K))) == 0 and np.count_nonzero(D - np.diag(np.diag(D))) == 0
        )

    def gains(self, task: str | int) -> tuple[np.ndarray, np.ndarray]:
        """(K̄ᵢ, D̄ᵢ) of a task (copies)."""
        s = self.hierarchy.block(self.index(task))
        return self.workspace.Kbar[s, s].copy(), self.workspace.Dbar[s, s].copy()

    def set_transition(self, mode: str) -> None:
        """Switch between "smooth", "hard" and "dls" while running."""
        mode = CONTROLLER_PARAMETERS["transition"].validate(mode)
        self._mode = code_of(mode)
        self.params = replace(self.params, transition=mode)

    def set_null_space_compliance(self, on: bool) -> None:
        on = CONTROLLER_PARAMETERS["null_space_compliance"].validate(on)
        if on and not self.hierarchy.ends_with_full_posture:
            raise InvalidTask("null-space compliance (30) needs an n-DOF posture task on the lowest level")
        self.params = replace(self.params, null_space_compliance=on)

    def _effort_vector(self, effort) -> np.ndarray:
        """The per-joint limits (n,) from ``effort`` and ``params.torque_limited_joints`` (inf: unlimited)."""
        model = self.model
        names = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv == 1]
        values = np.array(model.effortLimit, dtype=float)
        if effort is not None:
            if isinstance(effort, Mapping):
                index = {name: model.joints[model.getJointId(name)].idx_v for name in names}
                for name, value in effort.items():
                    if name not in index:
                        raise InvalidParameter("effort", f"no joint {name!r}; joints: {', '.join(names)}")
                    values[index[name]] = value
            else:
                arr = np.asarray(effort, dtype=float)
                if arr.shape != (self.n,):
                    raise InvalidParameter("effort", f"expected {self.n} values (one per joint), got {arr.shape}")
                values = arr.copy()
        if np.any(np.isnan(values)) or np.any(values < 0):
            raise InvalidParameter("effort", "each joint's effort must be ≥ 0 [N m or N] (0 or inf: unlimited)")
        values[values == 0.0] = np.inf
        patterns = [p for p in self.params.torque_limited_joints.replace(",", " ").split() if p]
        limited = np.zeros(self.n, dtype=bool)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if any(fnmatch.fnmatchcase(model.names[j], p) for p in patterns):
                limited[joint.idx_v : joint.idx_v + joint.nv] = True
        values[~limited] = np.inf
        return values

    @property
    def effort_limits(self) -> np.ndarray:
        """Per-joint |τ| limits (n,) the torque limits use [N m or N], inf where unlimited (a copy)."""
        return self._effort.copy()

    def set_torque_limits(self, on: bool) -> None:
        """Keep τ within :attr:`effort_limits`, giving up the lowest levels first (or not)."""
        on = CONTROLLER_PARAMETERS["torque_limits"].validate(on)
        ws = self.workspace
        ws.effort[:] = self._effort
        ws.limits_on[0] = int(on)
        ws.tau_scale[:] = 1.0
        # the limit levels at the top (a band's rows: they hold the joints off their stops) get the effort first
        kept = 0
        while kept < len(self.hierarchy.tasks) and self.hierarchy.tasks[kept].zero_reference:
            kept += 1
        ws.tau_kept[0] = max(kept, 1)
        ws.tau_report[:] = 0.0
        self.params = replace(self.params, torque_limits=on)

    def reset(self) -> None:
        """Forget the history (numerical derivative) and finish any fading immediately."""
        self._t_prev = None
        self.schedule.finish()

    # ------------------------------------------------------------------------------------ stepping
    def collocate(self, wrenches: Sequence[AppliedWrench]) -> np.ndarray:
        """F^ext_ẋ (Σm,) of applied wrenches, each task taking its share (:meth:`Task.collocate`), at the
        kinematics of the last :meth:`step` (or of the current one inside it)."""
        out = np.zeros(self.msum)
        h, model, data = self.hierarchy, self.model, self.dyn.data
        self.dyn.ensure_placements()
        for w in wrenches:
            try:
                fid = self._link_frame[w.link]
            except KeyError:
                raise InvalidTask(f"wrench on unknown link {w.link!r}") from None
            point = pin.updateFramePlacement(model, data, fid).act(np.asarray(w.point, dtype=float))
            joint = int(model.frames[fid].parentJoint)
            for i, task in enumerate(h.tasks):
                share = task.collocate(self.dyn, w.force, w.torque, point, joint)
                if share is not None:
                    out[h.block(i)] += share
        return out

    def step(
        self, q, dq, t: float, f_ext=None, tau_ext=None, wrenches: Sequence[AppliedWrench] | None = None
    ) -> StepResult:
        r"""One control step: τ of (21) at state (q, q̇) and time t [s].

        Args:
            q, dq: Joint positions and velocities (n,).
            t: Time [s]; drives the enable/disable fades and the numerical derivative.
            f_ext: External forces collocated to the tasks, F^ext_ẋᵢ (Assumption 3): a stacked
                (Σm,) array or a mapping task name → (mᵢ,). World axes; for rotation tasks the
                torque, for platform tasks (Fx, Fy, Tz). With null-space compliance the last level's
                entry is replaced by (30).
            tau_ext: External joint torques τ^ext (n,) (e.g. Σ Jᵀ wrench over all contacts).
            wrenches: Instead of ``f_ext``: the applied wrenches (world points and axes); each task
                collocates its share at this step's kinematics (:meth:`collocate`).
        """
        q = np.ascontiguousarray(q, dtype=float)
        dq = np.ascontiguousarray(dq, dtype=float)
        if q.shape != (self.n,) or dq.shape != (self.n,):
            raise SrwbcError(f"q and dq must have shape ({self.n},), got {q.shape} and {dq.shape}")
        dyn, ws, h = self.dyn, self.workspace, self.hierarchy
        self._dq_last = dq
        fused = self.fused and self.params.mu_mode == "numeric"
        # The dynamics terms in the one compiled call, unless Python needs them before it (a task of its
        # own kind, a reference still to hold, wrenches to collocate at the task frames).
        python_rows, python_dynamics = h.python_rows, h.python_dynamics
        tree = fused and self.kernel_tree and not (python_dynamics or self.references.missing or wrenches)
        dyn.update(q, dq, jacobians=not fused or bool(python_dynamics), pinocchio=not tree)
        if self.references.missing:
            self.references.hold_current(dyn, q)
        if f_ext is not None or tau_ext is not None or wrenches is not None or self._forces_set:
            self._set_forces(f_ext, tau_ext, wrenches)
        self.schedule.update(t)
        if python_rows or not fused:
            self._python_rows(dyn, ws, with_dot=True, q=q)
        if fused:  # the same computation as _step_parts, in one compiled call
            params = self.params
            dt, history = self._derivative_step(t)
            kernel.step(
                ws.struct, q, dq, self._mode, dt, params.mu_rate_limit, history, params.null_space_compliance, tree
            )
        else:
            self._step_parts(q, dq, t)
        self._t_prev = t
        buf = ws.reported.copy()
        diag = StepDiagnostics(
            t, h.names, h.kinds, self.offsets, self.schedule.enabled.copy(), ws.rank.copy(), buf, self._report_slices
        )
        if h.reporting:
            diag.reports = {h.names[i]: h.tasks[i].step_report(dyn) for i in h.reporting}
        return StepResult(buf[self._tau_slice], diag)

    def _python_rows(self, dyn: RobotDynamics, ws, with_dot: bool, q=None) -> None:
        """Jacobian rows (and, with ``q``, errors) of the levels the kernels do not compute, and the frame
        rows if the step will not compute them (any path but the one-call step)."""
        h = self.hierarchy
        if q is None or not self.fused or self.params.mu_mode != "numeric":
            kernel.gather_rows(ws.struct, with_dot)
            if h.limit_levels:
                kernel.limit_rows(ws.struct, dyn.q, dyn.dq, with_dot)
        for i in h.python_rows:
            s = h.block(i)
            task = h.tasks[i]
            task.jacobian(dyn, ws.J[s])
            if with_dot:
                task.jacobian_dot(dyn, ws.Jdot[s])
            if q is not None:
                task.error(dyn, q, self.references[i].position, ws.xerr[s])

    def _set_forces(self, f_ext, tau_ext, wrenches) -> None:
        ws = self.workspace
        if wrenches is not None:
            if f_ext is not None:
                raise SrwbcError("give f_ext or wrenches, not both")
            f_ext = self.collocate(wrenches) if len(wrenches) else None
        if f_ext is None and tau_ext is None:
            if self._forces_set:
                ws.fext[:] = 0.0
                ws.tau_ext[:] = 0.0
                self._forces_set = False
            return
        ws.fext[:] = self._stack_fext(f_ext)
        ws.tau_ext[:] = self._joint_torque(tau_ext)
        self._forces_set = True

    def _step_parts(self, q, dq, t) -> None:
        """The step kernel by kernel (see kernel.step), with the exact μ in between if asked for."""
        w = self.workspace.struct
        kernel.task_errors(w, q)
        dt, history = self._derivative_step(t)
        kernel.decompose(w, self._mode, history)
        if self.params.mu_mode == "exact":
            self.workspace.Jsh_dotT[:] = self.jsharp_derivative_exact(q, dq).T
        else:
            kernel.differentiate_jsharp(w, dt, self.params.mu_rate_limit, history)
        kernel.control_law(w, dq, self.params.null_space_compliance)

    def _derivative_step(self, t: float) -> tuple[float, bool]:
        """(dt, history) of the numerical derivative: no history on the first step or after a gap."""
        dt = (t - self._t_prev) if self._t_prev is not None else 0.0
        history = 0.0 < dt <= 10.0 * self.params.dt
        return (dt if history else 1.0), history

    def _joint_torque(self, tau_ext) -> np.ndarray | float:
        if tau_ext is None:
            return 0.0
        arr = np.asarray(tau_ext, dtype=float)
        if arr.shape != (self.n,):
            raise SrwbcError(f"tau_ext must have shape ({self.n},), got {arr.shape}")
        return arr

    def _stack_fext(self, f_ext) -> np.ndarray | float:
        if f_ext is None:
            return 0.0
        if isinstance(f_ext, Mapping):
            out = np.zeros(self.msum)
            for name, value in f_ext.items():
                out[self.hierarchy.block(self.index(name))] = value
            return out
        arr = np.asarray(f_ext, dtype=float)
        if arr.shape != (self.msum,):
            raise SrwbcError(f"f_ext must have shape ({self.msum},) or be a mapping task -> force")
        return arr

    def forward_dynamics(self, tau, tau_ext=None) -> np.ndarray:
        r"""q̈ = M⁻¹(τ + τ^ext − C q̇ − g) of the model at the last step's state (reuses its M = L Lᵀ)."""
        total = np.asarray(tau, dtype=float) if tau_ext is None else np.asarray(tau, dtype=float) + tau_ext
        out = np.empty(self.n)
        kernel.forward_dynamics(self.workspace.L, self.dyn.C, self.dyn.g, self._dq_last, total, out)
        return out

    # ---------------------------------------------------------------------------- introspection
    @property
    def thresholds(self) -> np.ndarray:
        """Effective δᵢ of the last step (r,), after enable/disable fades (a copy)."""
        return self.workspace.delta.copy()

    @property
    def jsharp_derivative(self) -> np.ndarray:
        """The numerical, rate-limited d/dt J̄^# of the last step (n, Σm) (a copy)."""
        return self.workspace.Jsh_dotT.T.copy()

    def adopt_state(self, other: Controller) -> None:
        """Take the step-to-step state of another controller of the same model and hierarchy: its workspace
        (warm starts, the history of the numerical d/dt J̄^#, the last step's results) and the time of its
        last step, so that the next step computes what ``other``'s would (a ghost robot joining mid-run).
        The schedule, references and parameters are the caller's to set."""
        if other.n != self.n or other.task_names != self.task_names:
            raise SrwbcError("adopt_state needs a controller of the same model and hierarchy")
        for f in kernel.LAYOUT:
            if not f.bound:
                getattr(self.workspace, f.name)[...] = getattr(other.workspace, f.name)
        self._t_prev = other._t_prev
        self._dq_last = other._dq_last.copy()

    def singular_directions(self, task: str | int) -> np.ndarray:
        """Uᵢ of the last step's decomposition (8) of a level, (mᵢ, mᵢ): column k is the task-space
        direction of σᵢ,ₖ (in the order of the reported σ; columns beyond the level's rank are not
        meaningful). 1/σᵢ,ₖ² is the mass or inertia the level reflects along it."""
        s = self.hierarchy.block(self.index(task))
        return self.workspace.UT[s, s].T.copy()

    def task_jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """(J, J̇) stacked over levels (Σm, n) at the last step (copies)."""
        return self.workspace.J.copy(), self.workspace.Jdot.copy()

    def desired_task_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """(ẋ_des, ẍ_des) stacked (Σm,) as the last step used them (copies)."""
        return self.workspace.xd_des.copy(), self.workspace.xdd_des.copy()

    def stacked_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(K̄, D̄) block-diagonal (Σm, Σm) (copies)."""
        return self.workspace.Kbar.copy(), self.workspace.Dbar.copy()

    def decomposition(self) -> Decomposition:
        """The decomposition of the last step (copies)."""
        return self._decomposition(self.workspace)

    @staticmethod
    def _decomposition(ws) -> Decomposition:
        return Decomposition(
            ws.off.copy(),
            ws.J.copy(),
            ws.M.copy(),
            ws.L.copy(),
            ws.JshT.T.copy(),
            ws.UT.T.copy(),
            ws.sig.copy(),
            ws.act.copy(),
            ws.VT.T.copy(),
            ws.rank.copy(),
        )

    def decompose_at(self, q, dq=None) -> Decomposition:
        """The decomposition at configuration q with the current thresholds (does not touch the state); ``dq``:
        the joint velocity a joint-limit level's velocity band reads (default 0: those rows position-only)."""
        q = np.asarray(q, dtype=float)
        aux, ws = self._aux, self._aux_ws
        aux.update_position(q)
        if dq is not None:
            aux.dq = np.asarray(dq, dtype=float)
        self._python_rows(aux, ws, with_dot=False)
        ws.delta[:] = self.workspace.delta
        ws.width[:] = self.workspace.width
        ws.Rwarm[:] = np.eye(self.msum)  # no warm start from another state
        ws.warm[:] = 0
        kernel.decompose(ws.struct, self._mode)
        return self._decomposition(ws)

    def jsharp_derivative_exact(self, q, dq, h: float = _EXACT_MU_STEP) -> np.ndarray:
        r"""d/dt J̄^# along q̇ by central differences of the decomposition (thresholds held fixed)."""
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        plus = self.decompose_at(q + h * dq, dq).Jsharp_all
        minus = self.decompose_at(q - h * dq, dq).Jsharp_all
        return (plus - minus) / (2.0 * h)
