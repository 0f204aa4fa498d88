"""Parsing the TOML configuration into the validated types of :mod:`srwbc_viz.control` (and the robot's).

The controller's parameters and task specs are validated by their own types (one validation, shared with
the GUI and scripts); this module reads the TOML tables, rejects unknown keys, and reports any error as
one :class:`~srwbc_viz.errors.ConfigError` that names the file, the key and what is allowed, before
anything is built. The robot file's keys are declared once (:mod:`srwbc_viz.robot.keys`) and read through that
declaration (:class:`srwbc_viz.schema.Table`). URDF link and joint names are read with ElementTree, so frame
names are checked here too, without Pinocchio.

Relative paths inside a TOML file are relative to the directory of that file.
"""

from __future__ import annotations

import fnmatch
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from srwbc_viz.control.params import (
    CONTROLLER_PARAMETERS,
    TASK_PARAMETERS,
    ControllerParams,
    non_negative,
    number,
    positive,
)
from srwbc_viz.control.tasks import PostureTask, TaskSpec, task_kind
from srwbc_viz.errors import ConfigError
from srwbc_viz.robot.collision import CollisionConfig
from srwbc_viz.robot.keys import ROBOT_FILE
from srwbc_viz.robot.limits import OVERRIDE_KEYS, SWITCHES, JointLimits, LimitError, parse_urdf_limits
from srwbc_viz.robot.urdf import RobotDescription, read_description
from srwbc_viz.schema import Table

__all__ = [
    "REPO_ROOT",
    "STATIC_CONFIG",
    "TRANSITIONS",
    "ControllerConfig",
    "RobotConfig",
    "Table",
    "load_controller",
    "load_robot",
    "non_negative",
    "number",
    "positive",
    "read_toml",
]

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The shipped configuration: inside the installed package (a wheel), or at the repository's top level.
STATIC_CONFIG = next(
    (
        p
        for p in (Path(__file__).resolve().parent / "static_config", REPO_ROOT / "static_config")
        if (p / "robot.toml").is_file()
    ),
    REPO_ROOT / "static_config",
)

TRANSITIONS = CONTROLLER_PARAMETERS["transition"].choices


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error becomes a ConfigError naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(path, "(file)", "file not found") from None
    except OSError as exc:  # a folder, no permission, ...
        raise ConfigError(path, "(file)", f"cannot read it: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "(syntax)", str(exc)) from None


# --------------------------------------------------------------------------------------------- URDF


@dataclass(frozen=True)
class RobotConfig:
    """A robot: its URDF (as read by :func:`srwbc_viz.robot.urdf.read_description`) and what the URDF does not say.

    Attributes:
        source: The TOML file.
        name: Short name.
        urdf: Resolved URDF path.
        description: The cleaned URDF: links, movable joints, limits, what was locked or added.
        armature: Rotor inertia per movable joint [kg m² or kg] (MuJoCo adds the same to M).
        home: Home position per movable joint [rad or m] (joints not listed: 0, clipped into their limits).
        platform_joints: Velocity-controlled joints (admittance interface); the others are torque-controlled.
        servo_velocity_gain: Velocity-servo gain per platform joint [N s/m or N m s/rad].
        servo_position_gain: Drift correction of the servo [1/s].
        servo_force_feedforward: The servo's command also carries the admittance's force: v_cmd + τ_p/k_v, so
            the servo applies the force the admittance's dynamics assumed (τ_p: the controller's platform
            entries) instead of building it up from a velocity error τ_p/k_v; off: the paper's runs.
        max_torque: Divergence bound on any commanded joint torque [N m or N].
        max_velocity: Divergence bound on any joint velocity [rad/s or m/s].
        package_dirs: Where ``package://`` meshes are looked for first.
        joint_limits: Position range, velocity and effort per movable joint (the URDF's, with
            ``[robot.joint_limits]``'s switches and overrides; :mod:`srwbc_viz.robot.limits`).
        controller: The robot's default controller file (``serve --robot``), if it names one.
        base, mimic: What the file chose (see :mod:`srwbc_viz.robot.urdf`).
        collision: ``[robot.collision]``: collision geometry on or off, meshes, exclusions
            (:mod:`srwbc_viz.robot.collision`).
    """

    source: Path
    name: str
    urdf: Path
    description: RobotDescription
    armature: Mapping[str, float]
    home: Mapping[str, float]
    platform_joints: tuple[str, ...] = ()
    servo_velocity_gain: tuple[float, ...] = ()
    servo_position_gain: float = 20.0
    max_torque: float = 5000.0
    max_velocity: float = 25.0
    package_dirs: tuple[Path, ...] = ()
    controller: Path | None = None
    base: str = "urdf"
    mimic: str = "follow"
    joint_limits: JointLimits | None = None
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    servo_force_feedforward: bool = False

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.description.joints)


def _strings(table: Table, key: str) -> list[str]:
    value = table.raw(key)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise table.error(key, "expected an array of strings")
    return value


def load_robot(path: str | Path = STATIC_CONFIG / "robot.toml") -> RobotConfig:
    """Load and validate a robot TOML file (its keys: :data:`srwbc_viz.robot.keys.ROBOT_FILE`, rendered in
    ``docs/configuration.rst``; an example: ``static_config/robot.toml``)."""
    path = Path(path)
    top = Table(read_toml(path), path, "", ROBOT_FILE)  # (every key read is declared in robot/keys.py)
    robot = top.table("robot")
    name = robot.string("name")
    urdf = (path.parent / robot.string("urdf")).resolve()
    base = robot.string("base")
    pose = robot.raw("base_pose")
    if not isinstance(pose, list) or len(pose) != 6:
        raise robot.error("base_pose", "expected 6 numbers: x, y, z [m], roll, pitch, yaw [rad]")
    with robot.attributing():
        pose = [number("base_pose", v, math.isfinite, "finite numbers") for v in pose]
    if base == "urdf" and robot.has("base_pose"):
        raise robot.error("base_pose", 'a pose needs base = "fixed" or "planar"')
    lock = _strings(robot, "lock")
    mimic = robot.string("mimic")
    inertia = robot.string("inertia")
    package_dirs = tuple((path.parent / d).resolve() for d in _strings(robot, "package_dirs"))
    controller = robot.raw("controller", None)
    if controller is not None and not isinstance(controller, str):
        raise robot.error("controller", "expected a path (string) to a controller TOML file")
    controller = (path.parent / controller).resolve() if controller else None
    raw_home = robot.table("home")
    home_values = {j: raw_home.number(j) for j in list(raw_home.data)}
    raw_home.finish()
    info = read_description(
        urdf, base=base, base_pose=pose, lock=lock, home=home_values, mimic=mimic, inertia=inertia, config=path
    )
    for j in home_values:
        if j not in info.joints and j not in info.locked:
            raise raw_home.error(j, f"not a movable joint of the URDF; joints: {', '.join(info.joints)}")
    home = {j: v for j, v in home_values.items() if j in info.joints}
    for j, value in zip(info.base_joints, pose[:2] + pose[5:], strict=False):
        home.setdefault(j, value)

    arm = robot.table("armature")
    default = arm.number("default")
    armature = dict.fromkeys(info.joints, default)
    assigned: set[str] = set()
    for pattern in [k for k in arm.data if k != "default"]:
        value = arm.number(pattern)
        matches = [j for j in info.joints if fnmatch.fnmatchcase(j, pattern)]
        if not matches:
            raise arm.error(pattern, f"pattern matches no movable joint; joints: {', '.join(info.joints)}")
        for j in matches:
            if j not in assigned:  # first matching pattern wins
                armature[j] = value
                assigned.add(j)
    arm.finish()
    joint_limits = _joint_limits(robot, info)
    collision = _collision(robot, info, path)
    robot.finish()

    platform = top.table("platform")
    joints = platform.raw("joints", list(info.base_joints))
    if not isinstance(joints, list) or any(j not in info.joints for j in joints) or len(set(joints)) != len(joints):
        raise platform.error(
            "joints", "expected distinct movable joints of the URDF; joints: " + ", ".join(info.joints)
        )
    kv = platform.raw("servo_velocity_gain", [_servo_gain(j) for j in joints])
    if isinstance(kv, int | float) and not isinstance(kv, bool):
        kv = [kv] * len(joints)
    if not isinstance(kv, list) or len(kv) != len(joints):
        raise platform.error("servo_velocity_gain", f"expected {len(joints)} numbers (one per platform joint)")
    with platform.attributing():
        kv = tuple(number("servo_velocity_gain", v, positive, "> 0") for v in kv)
    kp = platform.number("servo_position_gain")
    feedforward = platform.boolean("servo_force_feedforward")
    platform.finish()
    limits = top.table("limits")
    max_torque = limits.number("max_torque")
    max_velocity = limits.number("max_velocity")
    limits.finish()
    top.raw("verify", {})  # `srwbc-viz verify`'s settings: validated by srwbc_viz/verify/settings.py
    top.finish()
    return RobotConfig(
        path,
        name,
        urdf,
        info,
        armature,
        home,
        tuple(joints),
        kv,
        kp,
        max_torque,
        max_velocity,
        package_dirs,
        controller,
        base,
        mimic,
        joint_limits,
        collision,
        feedforward,
    )


def _collision(robot: Table, info: RobotDescription, path: Path) -> CollisionConfig:
    """``[robot.collision]``: switches, the SRDF, the excluded link pairs (:mod:`srwbc_viz.robot.collision`)."""
    table = robot.table("collision")
    enabled = table.boolean("enabled")
    meshes = table.string("meshes")
    fallback = table.string("fallback")
    srdf_name = table.string("srdf")
    srdf = (path.parent / srdf_name).resolve() if srdf_name else None
    if srdf is not None and not srdf.is_file():
        raise table.error("srdf", f"no such file: {srdf}")
    raw = table.raw("exclude")
    if not isinstance(raw, list):
        raise table.error("exclude", 'expected an array of link pairs, e.g. [["torso_1", "torso_2"]]')
    exclude = set()
    for k, pair in enumerate(raw):
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
            raise table.error(f"exclude[{k}]", f"expected two link names, got {pair!r}")
        for link in pair:
            if link not in info.links:
                raise table.error(
                    f"exclude[{k}]", f"{link!r} is not a link of the URDF; links: {', '.join(info.links)}"
                )
        if pair[0] == pair[1]:
            raise table.error(f"exclude[{k}]", f"a link is never checked against itself: {pair[0]!r}")
        exclude.add(tuple(sorted(pair)))
    table.finish()
    return CollisionConfig(enabled, meshes, fallback, srdf, tuple(sorted(exclude)))


def _joint_limits(robot: Table, info: RobotDescription) -> JointLimits:
    """``[robot.joint_limits]``: switches, and overrides by fnmatch pattern (:mod:`srwbc_viz.robot.limits`)."""
    table = robot.table("joint_limits", {})
    switches = {s: table.boolean(s, True) for s in SWITCHES}
    raw = table.table("override", {})
    overrides: dict[str, dict[str, float | bool]] = {}
    for pattern in list(raw.data):
        entry = raw.table(pattern)
        if not any(fnmatch.fnmatchcase(j, pattern) for j in info.joints):
            raise raw.error(pattern, f"pattern matches no movable joint; joints: {', '.join(info.joints)}")
        values: dict[str, float | bool] = {}
        for key in entry.data:
            if key not in OVERRIDE_KEYS:
                raise entry.error(key, f"unknown key of a joint-limit override; allowed: {', '.join(OVERRIDE_KEYS)}")
        for key in list(entry.data):
            value = entry.raw(key)
            if isinstance(value, bool):
                if key in ("lower", "upper"):
                    raise entry.error(key, "expected a number [rad or m]")
                values[key] = value
            elif key == "position":
                raise entry.error(key, "expected true or false (the joint's stop on or off)")
            elif key in ("velocity", "effort"):
                values[key] = entry.number(key, check=lambda x: 0 < x < math.inf, allowed="> 0, or true/false")
            else:
                values[key] = entry.number(key, check=math.isfinite, allowed="a finite number [rad or m]")
        overrides[pattern] = values
    table.finish()
    urdf = parse_urdf_limits(info.xml, info.limits)
    try:
        return JointLimits.build(urdf, switches, overrides)
    except LimitError as exc:
        raise table.error("override", str(exc)) from None


def _servo_gain(joint: str) -> float:
    """Velocity-servo gain of a platform joint [N s/m or N m s/rad] when robot.toml gives none: stiff
    enough to track the admittance of a 10–100 kg mobile base at 1 kHz (the default robot's are 4000, 400)."""
    return 400.0 if joint.endswith("yaw") else 4000.0


# ------------------------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class ControllerConfig:
    """A controller file, parsed: the controller-wide parameters and the hierarchy, highest priority first.

    Attributes:
        source: The TOML file.
        params: Validated :class:`~srwbc_viz.control.params.ControllerParams`.
        tasks: Validated :class:`~srwbc_viz.control.tasks.TaskSpec` per level.
    """

    source: Path
    params: ControllerParams
    tasks: tuple[TaskSpec, ...]

    def task(self, name: str) -> TaskSpec:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)


def load_controller(
    path: str | Path = STATIC_CONFIG / "controller.toml",
    robot: RobotConfig | None = None,
    overrides: dict | None = None,
    overrides_file: str | Path | None = None,
) -> ControllerConfig:
    """Parse a controller TOML file into validated parameters and task specs (names checked against the
    robot's URDF).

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
    c_file = path
    if overrides.get("controller"):
        c_data.update(overrides["controller"])
        c_file = ofile
    c = Table(c_data, c_file, "controller")
    values = {key: c.raw(key, None) for key in CONTROLLER_PARAMETERS}
    values = {key: value for key, value in values.items() if value is not None}
    ratio = c.raw("activation_width_ratio", None)  # the default of every task
    c.finish()
    with c.attributing():
        params = ControllerParams(**values)
    if ratio is not None:
        with c.attributing():
            ratio = TASK_PARAMETERS["activation_width_ratio"].validate(ratio)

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
    last = tasks[-1]
    full_posture = issubclass(last.kind_class, PostureTask) and last.dim == len(robot.joint_names)
    if params.null_space_compliance and not full_posture:
        raise ConfigError(
            c_file,
            "controller.null_space_compliance",
            "needs an n-DOF posture task on the lowest level (Section IV-C); "
            f"the last task is {last.name!r} ({last.kind}, m = {last.dim})",
        )
    top.finish()
    return ControllerConfig(path, params, tasks)


#: Keys every [[task]] table has (the kind's own keys come from its class: ``Task.options``).
_TASK_KEYS = (
    "name",
    "kind",
    "stiffness",
    "damping",
    "max_reflected_inertia",
    "activation_width_ratio",
    "impedance_only",
    "enabled",
)


def _load_task(t: Table, robot: RobotConfig, default_ratio: float | None) -> TaskSpec:
    info = robot.description
    with t.attributing():
        name = t.string("name")
        kind_cls = task_kind(t.string("kind"))
    fields = {key: t.raw(key, None) for key in _TASK_KEYS[2:]}
    for key in ("stiffness", "damping", "max_reflected_inertia"):
        if fields[key] is None:
            raise t.error(key, "missing (required)")
    if fields["activation_width_ratio"] is None and default_ratio is not None:
        fields["activation_width_ratio"] = default_ratio
    fields = {key: value for key, value in fields.items() if value is not None}
    options = {key: t.raw(key, None) for key in kind_cls.options}
    options = {key: value for key, value in options.items() if value is not None}
    t.finish(f"for a {kind_cls.kind} task")
    with t.attributing():
        options = kind_cls.resolve_options(options, info.links, tuple(info.joints))
        return TaskSpec(name, kind_cls.kind, options=options, **fields)
