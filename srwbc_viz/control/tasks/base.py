r"""What every task kind has: a validated specification, one interface, one registry.

A task kind is one subclass of :class:`Task` with a ``kind`` name; defining it registers it. The class
carries everything the rest of the program needs to know about the kind, so the engine, the telemetry,
the GUI, the configuration and the analysis ask the task, never compare kind names:

* its coordinates xᵢ, error x̃ᵢ and Jacobian rows Jᵢ, J̇ᵢ (:meth:`Task.error`, :meth:`Task.jacobian`);
* how an applied wrench maps onto its coordinates, F^ext_ẋᵢ (:meth:`Task.collocate`);
* how a target pose from a gizmo becomes its reference and back (:meth:`Task.reference_from_pose`,
  :meth:`Task.target_pose`), and where it is drawn (:attr:`Task.anchor`);
* its threshold unit (kg or kg m²) and a slider range, its error unit, its coordinates' names in logs;
* its own configuration keys (``frame``, ``joints``, ...) and how they are checked against a robot.

A :class:`TaskSpec` is a task as configured (frozen, validated when built); a :class:`Task` object is a
spec bound to a robot model by the controller. What changes while the controller runs (threshold,
enabled, gains, references) is the controller's state, not the task's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from srwbc_viz.control.kernel import KIND_OTHER
from srwbc_viz.control.params import TASK_PARAMETERS, number, type_name
from srwbc_viz.errors import InvalidParameter, InvalidTask

__all__ = ["AppliedWrench", "Reference", "Task", "TaskSpec", "task_kind", "task_kinds"]

_KINDS: dict[str, type[Task]] = {}


def task_kind(kind: str) -> type[Task]:
    """The task class registered under ``kind``; InvalidParameter (key ``kind``) if there is none."""
    try:
        return _KINDS[kind]
    except (KeyError, TypeError):
        raise InvalidParameter("kind", f"{kind!r} is not one of {', '.join(map(repr, _KINDS))}") from None


def task_kinds() -> tuple[str, ...]:
    """The registered kind names, in registration order."""
    return tuple(_KINDS)


@dataclass
class Reference:
    """Desired trajectory sample of one task: x_des, ẋ_des, ẍ_des (ẋ, ẍ have m entries)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class AppliedWrench:
    """An external wrench as the controller's sensing sees it (Assumption 3).

    Attributes:
        link: The link (a frame of the model) it acts on.
        point: Application point in the link's frame [m].
        force: [N] and torque: pure torque [N m], both in world axes.
    """

    link: str
    point: np.ndarray
    force: np.ndarray
    torque: np.ndarray


@dataclass(frozen=True)
class TaskSpec:
    r"""One priority level as configured, validated when built (:mod:`srwbc_viz.control.params`).

    Attributes:
        name: Unique name.
        kind: A registered kind (:func:`task_kinds`).
        stiffness: K̄ᵢ: m numbers (its diagonal) or m rows of m numbers (symmetric positive
            semi-definite) [N/m, Nm/rad]; given as one number it applies to every coordinate.
        damping: D̄ᵢ, same form [Ns/m, Nms/rad].
        max_reflected_inertia: Largest eigenvalue of Λᵢ before a direction is truncated
            [kg or kg m²]; the threshold is δᵢ = 1/sqrt(max_reflected_inertia) (Section III-A).
        activation_width_ratio: hᵢ/δᵢ of (17), 0 < ratio < 1 (the paper: 0.4).
        impedance_only: Drop F_ff and F_comp^dyn (Remark 2, the paper's posture level).
        enabled: Start enabled (disabled: δ multiplied by the controller's disable factor).
        options: The kind's own keys (``frame`` for frame tasks, ``joints`` for posture; see each kind's
            ``options``).
    """

    name: str
    kind: str
    stiffness: Any
    damping: Any
    max_reflected_inertia: float
    activation_width_ratio: float = 0.4
    impedance_only: bool = False
    enabled: bool = True
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise InvalidParameter("name", f"expected a non-empty string, got {self.name!r}")
        context = f"task {self.name!r}"
        try:
            cls = task_kind(self.kind)
            options = cls.check_options(dict(self.options))
            object.__setattr__(self, "options", options)
            dim = cls.dimension(options)
            for key in ("max_reflected_inertia", "activation_width_ratio", "impedance_only", "enabled"):
                object.__setattr__(self, key, TASK_PARAMETERS[key].validate(getattr(self, key)))
            for key in ("stiffness", "damping"):
                object.__setattr__(self, key, cls.gain(getattr(self, key), key, dim, options))
        except InvalidParameter as exc:
            raise exc.within(context) from None

    @property
    def dim(self) -> int:
        """Task dimension mᵢ."""
        return len(self.stiffness)

    @property
    def kind_class(self) -> type[Task]:
        return task_kind(self.kind)

    def matrix(self, key: str) -> np.ndarray:
        """K̄ᵢ (``"stiffness"``) or D̄ᵢ (``"damping"``) as an m×m array."""
        value = getattr(self, key)
        return np.array(value, dtype=float) if isinstance(value[0], tuple) else np.diag(np.array(value, dtype=float))

    def diagonal(self, key: str) -> np.ndarray:
        return np.diag(self.matrix(key)).copy()


class Task:
    r"""One priority level: a :class:`TaskSpec` and what its kind computes.

    Subclasses set the class attributes below and implement the coordinate methods; defining a
    subclass with a ``kind`` registers it (``controller.toml`` then accepts ``kind = "<name>"``).

    Class attributes:
        kind: The name in configuration files.
        kernel_kind: The kernels' code if they compute this kind's error (``KIND_OTHER``: :meth:`error`
            runs in Python before the compiled step).
        threshold_unit: Unit of ``max_reflected_inertia`` ("kg", "kg m²", or "kg, kg m²" where the
            coordinates mix lengths and angles).
        threshold_range: (low, high, step) of a slider for that threshold [threshold_unit].
        error_unit: Unit of :meth:`error_norm`.
        force_unit: Unit of its collocated external force F^ext_ẋᵢ ("N", "N m", or mixed).
        task_space: Whether its coordinates are a pose in task space (False: joint space).
        options: The kind's own configuration keys and what each accepts.
        needs_geometry: The controller gives it the robot's collision geometry (``use_geometry``, from
            ``Controller(..., geometry=)``) before binding it.
        uses_dynamics: Its Python rows read the controller's :class:`RobotDynamics` terms (False: it computes
            them from ``dyn.q`` alone, so the step keeps M, C, g in the kernels' tree).
        zero_reference: Its reference is always x_des = 0, ẋ_des = ẍ_des = 0 (a limit level, whose
            coordinates measure how deep the robot is in a band): neither holding the first pose nor a
            joint-space trajectory's forward kinematics sets it.
    """

    kind: ClassVar[str] = ""
    kernel_kind: ClassVar[int] = KIND_OTHER
    threshold_unit: ClassVar[str] = "kg"
    threshold_range: ClassVar[tuple[float, float, float]] = (1.0, 100.0, 0.5)
    error_unit: ClassVar[str] = "m"
    force_unit: ClassVar[str] = "N"
    task_space: ClassVar[bool] = True
    options: ClassVar[dict[str, str]] = {}
    zero_reference: ClassVar[bool] = False
    needs_geometry: ClassVar[bool] = False
    uses_dynamics: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("kind")
        if kind:
            if kind in _KINDS and _KINDS[kind] is not cls:
                raise TypeError(f"task kind {kind!r} is registered twice ({_KINDS[kind].__name__}, {cls.__name__})")
            _KINDS[kind] = cls

    def __init__(
        self,
        name: str,
        stiffness,
        damping,
        max_reflected_inertia: float,
        *,
        activation_width_ratio: float = 0.4,
        impedance_only: bool = False,
        enabled: bool = True,
        **options,
    ):
        self._init(
            TaskSpec(
                name,
                self.kind,
                stiffness,
                damping,
                max_reflected_inertia,
                activation_width_ratio,
                impedance_only,
                enabled,
                options,
            )
        )

    @classmethod
    def from_spec(cls, spec: TaskSpec) -> Task:
        """The task of ``spec`` (of its registered kind)."""
        kind_cls = task_kind(spec.kind)
        task = kind_cls.__new__(kind_cls)
        task._init(spec)
        return task

    def _init(self, spec: TaskSpec) -> None:
        self.spec = spec
        self.name = spec.name
        self.dim = spec.dim
        self._setup(spec.options)

    def _setup(self, options: Mapping[str, Any]) -> None:
        """Read the kind's options (called once, before binding)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, m={self.dim})"

    # ------------------------------------------------------------ configuration (class level)
    @classmethod
    def check_options(cls, options: dict[str, Any]) -> dict[str, Any]:
        """The kind's options, checked for form (not against a robot); unknown keys are errors."""
        for key in options:
            if key not in cls.options:
                allowed = ", ".join(cls.options) or "none"
                raise InvalidParameter(key, f"not an option of a {cls.kind} task; its options: {allowed}")
        return options

    @classmethod
    def resolve_options(cls, options: dict[str, Any], links: Sequence[str], joints: Sequence[str]) -> dict[str, Any]:
        """The options checked against a robot's link and movable-joint names, defaults filled in
        (configuration files are checked with this before any model is built)."""
        return cls.check_options(options)

    @classmethod
    def dimension(cls, options: Mapping[str, Any]) -> int:
        """mᵢ of a task with these options."""
        raise NotImplementedError

    @classmethod
    def gain(cls, value, key: str, dim: int, options: Mapping[str, Any]) -> tuple:
        """A gain (K̄ or D̄) normalised to m numbers (diagonal) or m rows of m numbers."""
        param = TASK_PARAMETERS[key]
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if isinstance(value, bool) or not isinstance(value, Sequence | int | float | np.floating):
            raise InvalidParameter(key, f"expected {dim} numbers (one per task coordinate), got {type_name(value)}")
        if not isinstance(value, Sequence):
            return (param.validate(value),) * dim
        if len(value) != dim:
            raise InvalidParameter(key, f"expected {dim} numbers (one per task coordinate), got {len(value)}")
        if all(isinstance(row, Sequence) for row in value):
            rows = tuple(tuple(number(key, v, math.isfinite, "finite numbers") for v in row) for row in value)
            arr = np.array(rows)
            if arr.shape != (dim, dim):
                raise InvalidParameter(key, f"expected {dim} numbers or a {dim}x{dim} matrix, got shape {arr.shape}")
            if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(arr).min() < -1e-12:
                raise InvalidParameter(key, "a matrix gain must be symmetric positive semi-definite")
            for v in np.diag(arr):  # the diagonal by the schema (PSD: it bounds the whole matrix)
                param.validate(float(v))
            if np.count_nonzero(arr - np.diag(np.diag(arr))) == 0:
                return tuple(float(v) for v in np.diag(arr))
            return rows
        return tuple(param.validate(v) for v in value)

    # ------------------------------------------------------------ what the program asks a task
    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of the task coordinates (log columns)."""
        return tuple(f"x{k}" for k in range(self.dim))

    @property
    def anchor(self) -> str | None:
        """Where the task is drawn and its target gizmo sits: a frame name, another point's name, or
        None (no pose, e.g. a posture task)."""
        return None

    @property
    def frames(self) -> tuple[str, ...]:
        """Frames whose placement and Jacobians the task needs from :class:`RobotDynamics`."""
        return ()

    @classmethod
    def error_norm(cls, error: np.ndarray) -> np.ndarray:
        """‖x̃ᵢ‖ of error rows (..., m) in :attr:`error_unit` (e.g. the rotation angle)."""
        return np.linalg.norm(error, axis=-1)

    @classmethod
    def error_difference(cls, error_a: np.ndarray, error_b: np.ndarray) -> np.ndarray:
        """How far apart two runs are, from their errors against the same reference (rows (..., m)), in
        :attr:`error_unit`: ‖x̃_a − x̃_b‖ for vector coordinates."""
        return np.linalg.norm(np.asarray(error_a) - np.asarray(error_b), axis=-1)

    def make_reference(self, position, velocity=None, acceleration=None) -> Reference:
        """A validated reference (velocity and acceleration default to zero)."""
        pos = self._position(position)
        vel = np.zeros(self.dim) if velocity is None else np.asarray(velocity, dtype=float).copy()
        acc = np.zeros(self.dim) if acceleration is None else np.asarray(acceleration, dtype=float).copy()
        for what, arr in (("velocity", vel), ("acceleration", acc)):
            if arr.shape != (self.dim,) or not np.isfinite(arr).all():
                raise InvalidTask(f"task {self.name!r}: {what} must be {self.dim} finite numbers, got {arr}")
        return Reference(pos, vel, acc)

    def _position(self, position) -> np.ndarray:
        arr = np.asarray(position, dtype=float)
        if arr.shape != (self.dim,):
            raise InvalidTask(f"task {self.name!r}: position must have shape ({self.dim},), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise InvalidTask(f"task {self.name!r}: position must be finite, got {arr}")
        return arr.copy()

    def reference_from_pose(self, position: np.ndarray, rotation: np.ndarray):
        """The reference position of a target pose (world position [m], rotation matrix) dragged in a GUI;
        None if the kind has no pose."""
        return None

    def target_pose(self, reference_position, position: np.ndarray, rotation: np.ndarray):
        """(position, rotation) that shows ``reference_position``; what the reference does not fix is
        taken from the current anchor pose (``position``, ``rotation``)."""
        return position, rotation

    @classmethod
    def reference_path(cls, times, positions):
        """A C² path through reference positions at times (at rest at its ends, held outside): a callable
        t ↦ (x_des, ẋ_des, ẍ_des). Vector coordinates: a spline through the values."""
        from srwbc_viz.control.trajectory import Spline

        return Spline(times, np.array([np.asarray(p, dtype=float) for p in positions]))

    def pack_reference(self, position, vec: np.ndarray, rot: np.ndarray) -> None:
        """Write the reference position where the kernels read it: ``vec`` (m,) or ``rot`` (3, 3)."""
        vec[:] = position

    # ------------------------------------------------------------ bound to a model (the controller)
    def bind(self, model, frame_slots: Mapping[str, int]) -> None:
        """Resolve names against the Pinocchio model (called once by the controller)."""

    def jacobian(self, dyn, out: np.ndarray) -> None:
        """Write Jᵢ (m, n) to ``out``."""
        raise NotImplementedError

    def jacobian_dot(self, dyn, out: np.ndarray) -> None:
        """Write J̇ᵢ (m, n) to ``out``."""
        raise NotImplementedError

    def current(self, dyn, q: np.ndarray):
        """Current task coordinates xᵢ in the reference's representation."""
        raise NotImplementedError

    def error(self, dyn, q: np.ndarray, reference_position, out: np.ndarray) -> None:
        """Write x̃ᵢ = xᵢ − xᵢ,des (m,) to ``out``."""
        raise NotImplementedError

    def use_geometry(self, geometry) -> None:
        """Receive the robot's collision geometry (kinds with ``needs_geometry``)."""

    def follow(self, dyn, source) -> None:
        """From now on evaluate at ``dyn`` from a copy of what this task remembers of its evaluations at ``source``
        (``Controller.decompose_at``: the rows the step's own history gives at a state). Only kinds whose rows
        depend on their history do anything (the self-collision level's pair measurements, row order and M⁻¹)."""

    def step_report(self, dyn):
        """What the level reports of the step just computed with ``dyn`` (in ``StepDiagnostics.reports``), or
        None (most kinds: their level's diagnostics say it all)."""
        return None

    def anchor_pose(self, dyn) -> tuple[np.ndarray, np.ndarray] | None:
        """World pose (position, rotation matrix) of the anchor at the dynamics' last update."""
        return None

    def collocate(
        self, dyn, force: np.ndarray, torque: np.ndarray, point: np.ndarray, wrench_joint: int
    ) -> np.ndarray | None:
        """This task's share F^ext_ẋᵢ (m,) of an applied wrench (Assumption 3), or None if it has none.

        Args:
            dyn: The dynamics at this step. force, torque: World axes [N, N m]. point: The application
                point in world coordinates [m]. wrench_joint: The model joint carrying the wrench's link.
        """
        return None
