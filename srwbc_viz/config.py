"""Loading and validating the TOML configuration into frozen dataclasses (stdlib only).

Every value is checked when it is read. A wrong key, type, dimension, frame or joint name, or a value
out of range raises one :class:`~srwbc_viz.errors.ConfigError` that names the file, the key and what
is allowed, before anything is built from it. URDF link and joint names are read with ElementTree, so
frame names are checked here too, without Pinocchio.

Relative paths inside a TOML file are relative to the directory of that file.
"""

from __future__ import annotations

import fnmatch
import math
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from srwbc_viz.errors import ConfigError

__all__ = [
    "MU_MODES",
    "REPO_ROOT",
    "STATIC_CONFIG",
    "TASK_KINDS",
    "TRANSITIONS",
    "ControllerConfig",
    "RobotConfig",
    "Table",
    "TaskConfig",
    "UrdfInfo",
    "load_controller",
    "load_robot",
    "non_negative",
    "number",
    "positive",
    "read_toml",
    "read_urdf_info",
]

REPO_ROOT = Path(__file__).resolve().parents[1]
STATIC_CONFIG = REPO_ROOT / "static_config"

#: Task kinds and their dimension (None: one coordinate per joint of the task).
TASK_KINDS: dict[str, int | None] = {"platform_pose": 3, "translation": 3, "rotation": 3, "posture": None}
#: Transition modes: the paper's smooth activation (17), step truncation at δ, damped least squares.
TRANSITIONS = ("smooth", "hard", "dls")
MU_MODES = ("numeric", "exact")

_MISSING = object()


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error becomes a ConfigError naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(path, "(file)", "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "(syntax)", str(exc)) from None


class Table:
    """A TOML table being read: every key taken is checked, leftovers are errors."""

    def __init__(self, data: Any, file: Path, key: str):
        if not isinstance(data, dict):
            raise ConfigError(file, key or "(top level)", f"expected a table, got {_type_name(data)}")
        self.data, self.file, self.key = data, file, key
        self._taken: set[str] = set()

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, reason: str) -> ConfigError:
        return ConfigError(self.file, self.path(name), reason)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._taken.add(name)
        if name not in self.data:
            if default is _MISSING:
                raise self.error(name, "missing (required)")
            return default
        return self.data[name]

    def table(self, name: str, default: Any = _MISSING) -> Table:
        return Table(self.raw(name, default), self.file, self.path(name))

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {_type_name(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"{value!r} is not one of {', '.join(map(repr, choices))}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {_type_name(value)}")
        return value

    def number(self, name: str, default: Any = _MISSING, *, check: Callable[[float], bool] | None = None,
               allowed: str = "") -> float:
        return number(self.raw(name, default), self.error, name, check, allowed)

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self._taken]
        if unknown:
            allowed = ", ".join(sorted(self._taken)) or "(none)"
            raise self.error(unknown[0], f"unknown key; allowed keys here: {allowed}")


def _type_name(value: Any) -> str:
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean", int: "an integer",
            float: "a number"}.get(type(value), type(value).__name__)


def number(value: Any, error: Callable[[str, str], ConfigError], name: str,
            check: Callable[[float], bool] | None, allowed: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(name, f"expected a number{f' ({allowed})' if allowed else ''}, got {_type_name(value)}")
    value = float(value)
    if math.isnan(value) or (check is not None and not check(value)):
        raise error(name, f"{value:g} is out of range; allowed: {allowed}")
    return value


def positive(x: float) -> bool:
    return 0.0 < x < math.inf


def non_negative(x: float) -> bool:
    return 0.0 <= x < math.inf


# --------------------------------------------------------------------------------------------- URDF


@dataclass(frozen=True)
class UrdfInfo:
    """Names read from a URDF without building a model.

    Attributes:
        links: All link names (every link is a frame for the controller).
        joints: Movable joint names in file order, with their type.
    """

    links: tuple[str, ...]
    joints: dict[str, str]


def read_urdf_info(path: Path, file: Path, key: str) -> UrdfInfo:
    """Read link and movable-joint names from a URDF (errors are reported against ``file``/``key``)."""
    if not path.is_file():
        raise ConfigError(file, key, f"URDF file {str(path)!r} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(file, key, f"URDF {str(path)!r} is not valid XML: {exc}") from None
    links = tuple(link.get("name", "") for link in root.iter("link"))
    joints = {j.get("name", ""): j.get("type", "") for j in root.iter("joint") if j.get("type") != "fixed"}
    for name, jtype in joints.items():
        if jtype not in ("revolute", "prismatic"):
            # continuous (nq = 2), planar and floating joints would break q <-> task coordinates 1:1.
            raise ConfigError(file, key, f"URDF joint {name!r} has type {jtype!r}; supported: revolute, "
                              "prismatic (give continuous joints limits to make them revolute)")
    return UrdfInfo(links, joints)


# -------------------------------------------------------------------------------------------- robot


@dataclass(frozen=True)
class RobotConfig:
    """A robot: its URDF and what the URDF does not say.

    Attributes:
        source: The TOML file.
        name: Short name.
        urdf: Resolved URDF path.
        urdf_info: Link and joint names of the URDF.
        armature: Rotor inertia per movable joint [kg m² or kg] (MuJoCo adds the same to M).
        home: Home position per movable joint [rad or m] (joints not listed: 0).
        platform_joints: Velocity-controlled joints (admittance interface); the others are torque-controlled.
        servo_velocity_gain: Velocity-servo gain per platform joint [N s/m or N m s/rad].
        servo_position_gain: Drift correction of the servo [1/s].
        max_torque: Divergence bound on any commanded joint torque [N m or N].
        max_velocity: Divergence bound on any joint velocity [rad/s or m/s].
    """

    source: Path
    name: str
    urdf: Path
    urdf_info: UrdfInfo
    armature: Mapping[str, float]
    home: Mapping[str, float]
    platform_joints: tuple[str, ...] = ()
    servo_velocity_gain: tuple[float, ...] = ()
    servo_position_gain: float = 20.0
    max_torque: float = 5000.0
    max_velocity: float = 25.0

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.urdf_info.joints)


def load_robot(path: str | Path = STATIC_CONFIG / "robot.toml") -> RobotConfig:
    """Load and validate a robot TOML file (see ``static_config/robot.toml``)."""
    path = Path(path)
    top = Table(read_toml(path), path, "")
    robot = top.table("robot")
    name = robot.string("name")
    urdf = (path.parent / robot.string("urdf")).resolve()
    info = read_urdf_info(urdf, path, robot.path("urdf"))

    armature = dict.fromkeys(info.joints, 0.0)
    arm = robot.table("armature", {})
    assigned: set[str] = set()
    for pattern in list(arm.data):
        value = arm.number(pattern, check=non_negative, allowed="≥ 0 [kg m² or kg]")
        matches = [j for j in info.joints if fnmatch.fnmatchcase(j, pattern)]
        if not matches:
            raise arm.error(pattern, f"pattern matches no movable joint; joints: {', '.join(info.joints)}")
        for j in matches:
            if j not in assigned:  # first matching pattern wins
                armature[j] = value
                assigned.add(j)
    arm.finish()

    home_table = robot.table("home", {})
    home = _joint_values(home_table, info, allowed="a position [rad or m]")
    robot.finish()

    platform = top.table("platform", {})
    joints = platform.raw("joints", [])
    if not isinstance(joints, list) or any(j not in info.joints for j in joints) or len(set(joints)) != len(joints):
        raise platform.error("joints", "expected distinct movable joints of the URDF; joints: "
                             + ", ".join(info.joints))
    kv = platform.raw("servo_velocity_gain", [1000.0] * len(joints))
    if isinstance(kv, int | float) and not isinstance(kv, bool):
        kv = [kv] * len(joints)
    if not isinstance(kv, list) or len(kv) != len(joints):
        raise platform.error("servo_velocity_gain", f"expected {len(joints)} numbers (one per platform joint)")
    kv = tuple(number(v, platform.error, "servo_velocity_gain", positive, "> 0") for v in kv)
    kp = platform.number("servo_position_gain", 20.0, check=non_negative, allowed="≥ 0 [1/s]")
    platform.finish()
    limits = top.table("limits", {})
    max_torque = limits.number("max_torque", 5000.0, check=positive, allowed="> 0 [N m or N]")
    max_velocity = limits.number("max_velocity", 25.0, check=positive, allowed="> 0 [rad/s or m/s]")
    limits.finish()
    top.finish()
    return RobotConfig(path, name, urdf, info, armature, home, tuple(joints), kv, kp, max_torque, max_velocity)


def _joint_values(table: Table, info: UrdfInfo, allowed: str) -> dict[str, float]:
    values: dict[str, float] = {}
    for joint in list(table.data):
        if joint not in info.joints:
            raise table.error(joint, f"not a movable joint of the URDF; joints: {', '.join(info.joints)}")
        values[joint] = table.number(joint, allowed=allowed)
    table.finish()
    return values


# ------------------------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class TaskConfig:
    r"""One priority level of the hierarchy.

    Attributes:
        name: Unique task name.
        kind: One of :data:`TASK_KINDS`.
        frame: Task frame (a URDF link) for frame tasks, None for posture.
        joints: Posture joints (all movable joints by default), None for frame tasks.
        stiffness: Diagonal of K̄ᵢ, one entry per task coordinate [N/m, Nm/rad].
        damping: Diagonal of D̄ᵢ [Ns/m, Nms/rad].
        max_reflected_inertia: Largest eigenvalue of Λᵢ the task may reflect before a direction is
            truncated [kg for translations, kg m² for rotations]; δᵢ = 1/sqrt(max_reflected_inertia).
        activation_width_ratio: hᵢ/δᵢ of the activation (17), 0 < ratio < 1.
        impedance_only: Drop F_ff and F_comp^dyn (Remark 2; the paper does this for the posture level).
        enabled: Whether the task starts enabled.
    """

    name: str
    kind: str
    frame: str | None
    joints: tuple[str, ...] | None
    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    max_reflected_inertia: float
    activation_width_ratio: float
    impedance_only: bool
    enabled: bool

    @property
    def dim(self) -> int:
        return len(self.stiffness)


@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters and the task hierarchy, highest priority first.

    Attributes:
        source: The TOML file.
        dt: Control period [s].
        transition: "smooth" (activation (17)), "hard" (step truncation at δ) or "dls" (damped
            least squares, a(σ) = σ²/(σ² + λ²) with λ = (1 - ratio/2)·δ).
        disable_factor: A disabled task's δ is multiplied by this (the paper: 50).
        fade_time: Duration of the δ ramp when a task is disabled or enabled [s].
        null_space_compliance: Use (30) for the lowest (posture) level's external force.
        mu_mode: "numeric" (backward difference of J̄^# with rate limiter, Remark 2) or "exact"
            (central difference along q̇, two extra decompositions a step; for validation).
        mu_rate_limit: Slew-rate limit of each entry of the numerical d/dt J̄^# [unit of J̄^# / s²].
        tasks: The hierarchy.
    """

    source: Path
    dt: float
    transition: str
    disable_factor: float
    fade_time: float
    null_space_compliance: bool
    mu_mode: str
    mu_rate_limit: float
    tasks: tuple[TaskConfig, ...]

    def task(self, name: str) -> TaskConfig:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)


def load_controller(path: str | Path = STATIC_CONFIG / "controller.toml",
                    robot: RobotConfig | None = None, overrides: dict | None = None,
                    overrides_file: str | Path | None = None) -> ControllerConfig:
    """Load and validate a controller TOML file against the robot's URDF names.

    Args:
        path: The controller TOML.
        robot: The robot it controls (default: the default robot).
        overrides: Optional ``{"controller": {key: value}, "task": {task name: {key: value}}}``
            (a scenario's changes); overridden tables are validated and reported against
            ``overrides_file``.
    """
    path = Path(path)
    robot = robot if robot is not None else load_robot()
    data = read_toml(path)
    overrides = overrides or {}
    ofile = Path(overrides_file) if overrides_file is not None else path
    top = Table(data, path, "")
    c_data = dict(top.raw("controller"))
    c_file, c_key = path, "controller"
    if overrides.get("controller"):
        c_data.update(overrides["controller"])
        c_file = ofile
    c = Table(c_data, c_file, c_key)
    dt = c.number("dt", 0.001, check=lambda x: 0 < x <= 0.1, allowed="0 < dt ≤ 0.1 [s]")
    transition = c.string("transition", "smooth", TRANSITIONS)
    ratio = c.number("activation_width_ratio", 0.4, check=lambda x: 0 < x < 1, allowed="0 < h/δ < 1")
    disable_factor = c.number("disable_factor", 50.0, check=lambda x: 1 < x < math.inf, allowed="> 1")
    fade_time = c.number("fade_time", 1.0, check=non_negative, allowed="≥ 0 [s]")
    nsc = c.boolean("null_space_compliance", False)
    mu_mode = c.string("mu_mode", "numeric", MU_MODES)
    mu_rate = c.number("mu_rate_limit", 20.0, check=lambda x: x > 0, allowed="> 0 [1/s²] (inf: off)")
    c.finish()

    raw_tasks = top.raw("task")
    if not isinstance(raw_tasks, list) or not raw_tasks:
        raise ConfigError(path, "task", "expected one or more [[task]] tables (highest priority first)")
    task_overrides = dict(overrides.get("task", {}))
    known = [t.get("name") for t in raw_tasks if isinstance(t, dict)]
    for name in task_overrides:
        if name not in known:
            raise ConfigError(ofile, f"task.{name}", f"no such task; tasks: {', '.join(map(str, known))}")
    tasks = []
    for k, t in enumerate(raw_tasks, 1):
        name = t.get("name") if isinstance(t, dict) else None
        if name in task_overrides:
            table = Table({**t, **task_overrides[name]}, ofile, f"task.{name}")
        else:
            table = Table(t, path, f"task[{k}]")
        tasks.append(_load_task(table, robot, ratio))
    tasks = tuple(tasks)
    names = [t.name for t in tasks]
    for k, name in enumerate(names, 1):
        if names.index(name) != k - 1:
            raise ConfigError(path, f"task[{k}].name", f"{name!r} is used twice; task names must be unique")
    if nsc and (tasks[-1].kind != "posture" or tasks[-1].dim != len(robot.joint_names)):
        raise ConfigError(c_file, "controller.null_space_compliance",
                          "needs an n-DOF posture task on the lowest level (Section IV-C); "
                          f"the last task is {tasks[-1].name!r} ({tasks[-1].kind}, m = {tasks[-1].dim})")
    top.finish()
    return ControllerConfig(path, dt, transition, disable_factor, fade_time, nsc, mu_mode, mu_rate, tasks)


def _load_task(t: Table, robot: RobotConfig, default_ratio: float) -> TaskConfig:
    info = robot.urdf_info
    name = t.string("name")
    kind = t.string("kind", choices=tuple(TASK_KINDS))
    frame: str | None = None
    joints: tuple[str, ...] | None = None
    if kind == "posture":
        joint_list = t.raw("joints", list(info.joints))
        if not isinstance(joint_list, list) or not joint_list:
            raise t.error("joints", "expected a non-empty array of joint names")
        for j in joint_list:
            if j not in info.joints:
                raise t.error("joints", f"{j!r} is not a movable joint; joints: {', '.join(info.joints)}")
        if len(set(joint_list)) != len(joint_list):
            raise t.error("joints", "a joint is listed twice")
        joints = tuple(joint_list)
        dim = len(joints)
    else:
        frame = t.string("frame")
        if frame not in info.links:
            raise t.error("frame", f"{frame!r} is not a link of {robot.urdf.name}; links: {', '.join(info.links)}")
        dim = TASK_KINDS[kind]
        assert dim is not None
    stiffness = _gains(t, "stiffness", dim, joints, "≥ 0 [N/m or Nm/rad]")
    damping = _gains(t, "damping", dim, joints, "≥ 0 [Ns/m or Nms/rad]")
    max_refl = t.number("max_reflected_inertia", check=positive,
                        allowed="> 0 [kg for translations, kg m² for rotations]")
    ratio = t.number("activation_width_ratio", default_ratio, check=lambda x: 0 < x < 1, allowed="0 < h/δ < 1")
    impedance_only = t.boolean("impedance_only", False)
    enabled = t.boolean("enabled", True)
    t.finish()
    return TaskConfig(name, kind, frame, joints, stiffness, damping, max_refl, ratio, impedance_only, enabled)


def _gains(t: Table, key: str, dim: int, joints: tuple[str, ...] | None, allowed: str) -> tuple[float, ...]:
    """A gain: one number for all coordinates, an array of ``dim`` numbers, or (posture) a table
    ``{default = ..., <joint> = ...}``."""
    value = t.raw(key)
    if isinstance(value, dict):
        if joints is None:
            raise t.error(key, f"a table of per-joint values is only allowed for posture tasks; give {dim} numbers")
        sub = Table(value, t.file, t.path(key))
        default = sub.number("default", math.nan, allowed=allowed) if sub.has("default") else None
        per_joint: dict[str, float] = {}
        for j in [k for k in value if k != "default"]:
            if j not in joints:
                raise sub.error(j, f"not a joint of this posture task; joints: {', '.join(joints)}")
            per_joint[j] = sub.number(j, check=non_negative, allowed=allowed)
        sub.finish()
        if default is not None and not non_negative(default):
            raise sub.error("default", f"{default:g} is out of range; allowed: {allowed}")
        missing = [j for j in joints if j not in per_joint]
        if missing and default is None:
            raise sub.error("default", f"missing: joints {', '.join(missing)} have no value and there is no default")
        return tuple(per_joint.get(j, default) for j in joints)  # type: ignore[misc]
    if isinstance(value, list):
        if len(value) != dim:
            raise t.error(key, f"expected {dim} numbers (one per task coordinate), got {len(value)}")
        return tuple(number(v, lambda _n, r: t.error(key, r), key, non_negative, allowed) for v in value)
    return (number(value, t.error, key, non_negative, allowed),) * dim
