r"""Scenario files: a TOML file with robot, controller (and overrides), initial state, references, events.

Format (see ``static_config/scenarios/*.toml``)::

    [scenario]      name, description, duration [s], robot, controller (paths relative to the file)
    [controller]    overrides of the controller file's [controller] keys
    [task.<name>]   overrides of one [[task]] of the controller file
    [initial]       offset = {joint = value}: q(0) = q_ref(0) + offset (initial joint errors)
    [reference]     start = "home" (or a table of joint values)
    [[reference.keyframe]]  t = ..., joints = {joint = value}  (absolute values; each joint follows
                            a C² curve through the keys that list it, at rest at its first and last
                            key; list a joint again to hold it)
    [[reference.target]]    t = ..., task = "...", position = [x, y, z] and/or rpy = [r, p, y] or
                            quaternion = [w, x, y, z] (world frame): a Cartesian waypoint of a task; its
                            reference runs C² from its pose at t = 0 through its waypoints
                            (``Task.reference_path``) instead of following the joint keyframes
    [reference.platform_circle]  radius, period, start, ramp, end
    [[event]]       t = ..., and one of: disable / enable = "task", wrench = {id, link, force,
                    torque, point} (with optional until = t_end), clear_wrench = "id",
                    threshold = {task, max_reflected_inertia}, transition = "hard"
    [analysis]      counterfactual_without = ["wrench id", ...]: also run without these wrenches
    [[world.object]]  name, shape, size, position, rpy/quaternion, free, mass, friction, rgba: an object
                      of the world (``srwbc_viz.scenario.objects``)

:func:`load_scenario` reads the sections in this order; each section's reader below validates its own keys
(errors name the file, the key and what is allowed).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from srwbc_viz.config import (
    STATIC_CONFIG,
    TRANSITIONS,
    ControllerConfig,
    RobotConfig,
    Table,
    load_controller,
    load_robot,
    read_toml,
)
from srwbc_viz.errors import ConfigError
from srwbc_viz.scenario.keys import SCENARIO_FILE
from srwbc_viz.scenario.objects import read_objects
from srwbc_viz.scenario.references import PlatformCircle
from srwbc_viz.scenario.settings import apply_settings
from srwbc_viz.scenario.spec import Scenario, TimedCommand, Waypoint
from srwbc_viz.scenario.tables import read_event, read_targets
from srwbc_viz.sim.commands import ApplyWrench

__all__ = ["SCENARIOS", "list_scenarios", "load_scenario", "resolve_scenario"]

SCENARIOS = STATIC_CONFIG / "scenarios"


def list_scenarios(folder: str | Path | None = None, robot: str | Path | None = None) -> list[str]:
    """Names of the scenarios shipped in static_config/scenarios, or (``folder``) the paths of the scenario
    files in a folder; with ``robot``, only those of that robot file."""
    if folder is None:
        found = sorted(SCENARIOS.glob("*.toml"))
    else:
        found = sorted(Path(folder).glob("*.toml"))
    out = []
    for p in found:
        try:
            data = read_toml(p)
        except ConfigError:
            continue
        if "scenario" not in data:
            continue
        if robot is not None:
            robot_file = data["scenario"].get("robot", str(STATIC_CONFIG / "robot.toml"))
            if (p.parent / str(robot_file)).resolve() != Path(robot).resolve():
                continue
        out.append(p.stem if folder is None else str(p))
    return out


def resolve_scenario(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():  # (a folder named like a scenario, e.g. a run's output, is not one)
        return p
    candidate = SCENARIOS / f"{name_or_path}.toml"
    if not candidate.exists() and p.is_dir() and (p.is_absolute() or len(p.parts) > 1):
        raise ConfigError(p, "(file)", "is a folder; give a scenario .toml file or the name of a shipped scenario")
    if not candidate.exists():
        raise ConfigError(
            candidate,
            "(file)",
            f"no scenario {str(name_or_path)!r}; scenarios: "
            f"{', '.join(list_scenarios())} (or give a path to a .toml file)",
        )
    return candidate


def load_scenario(
    name_or_path: str | Path,
    transition: str | None = None,
    controller: dict | None = None,
    settings: Mapping[str, Any] | None = None,
) -> Scenario:
    """Load and validate a scenario (a name in static_config/scenarios or a path).

    Args:
        transition: Override of the controller's transition mode ("smooth", "hard", "dls").
        controller: Further overrides of [controller] keys (e.g. ``{"activation_width_ratio": 0.3}``).
        settings: Values for dotted keys of the scenario file, put into its parsed TOML before it is
            validated (:func:`apply_settings`); an invalid one fails like a wrong value in the file.
    """
    path = resolve_scenario(name_or_path)
    top = _read(path, settings or {})
    s = top.table("scenario")
    name = s.string("name", path.stem)
    description = s.string("description", "")
    duration = s.number("duration")
    robot_path = (path.parent / s.string("robot", str(STATIC_CONFIG / "robot.toml"))).resolve()
    controller_path = (path.parent / s.string("controller", str(STATIC_CONFIG / "controller.toml"))).resolve()
    s.finish()
    robot = load_robot(robot_path)
    config = _controller(top, path, controller_path, robot, transition, controller)

    initial = top.table("initial", {})
    offset = _joint_values(initial.table("offset", {}), robot)
    initial.finish()
    start, keyframes, targets, circle = _reference(top.table("reference", {}), robot, config)
    analysis = top.table("analysis", {})
    counterfactual = _counterfactual(analysis)
    events = _events(top, path, config, robot)
    objects = read_objects(top, path)
    top.finish()
    _check_counterfactual(analysis, counterfactual, events)
    return Scenario(
        path,
        name,
        description,
        duration,
        robot,
        config,
        start,
        keyframes,
        circle,
        offset,
        events,
        counterfactual,
        targets,
        objects,
    )


def _read(path: Path, settings: Mapping[str, Any]) -> Table:
    """The file's top table with ``settings`` applied; a robot file reads as free play with its default
    hierarchy."""
    data = read_toml(path)
    if "robot" in data and "scenario" not in data:
        data = {
            "scenario": {
                "name": "free",
                "description": "Hold the home pose.",
                "robot": path.name,
                "controller": str(_default_controller(path, data)),
            }
        }
    return Table(apply_settings(data, settings, path), path, "", SCENARIO_FILE)  # (keys: scenario/keys.py)


def _controller(
    top: Table,
    path: Path,
    controller_path: Path,
    robot: RobotConfig,
    transition: str | None,
    extra: dict | None,
) -> ControllerConfig:
    """The controller file with the scenario's [controller] and [task.<name>] overrides, then the caller's
    (``extra``, the ``transition``)."""
    overrides = {
        "controller": {**dict(top.raw("controller", {})), **(extra or {})},
        "task": dict(top.raw("task", {})),
    }
    if transition is not None:
        if transition not in TRANSITIONS:
            raise ConfigError(
                path, "transition (command line)", f"{transition!r} is not one of {', '.join(TRANSITIONS)}"
            )
        overrides["controller"]["transition"] = transition
    return load_controller(controller_path, robot, overrides, path)


def _joint_values(table: Table, robot: RobotConfig) -> dict[str, float]:
    """A table {joint = value} of the robot's movable joints [rad or m]."""
    joints = robot.description.joints
    values = {}
    for j in list(table.data):
        if j not in joints:
            raise table.error(j, f"not a movable joint of the robot; joints: {', '.join(joints)}")
        values[j] = table.number(j, allowed="a joint value [rad or m]")
    table.finish()
    return values


def _reference(
    ref: Table, robot: RobotConfig, controller: ControllerConfig
) -> tuple[dict[str, float], tuple, dict[str, tuple[Waypoint, ...]], PlatformCircle | None]:
    """[reference]: the start posture, the keyframes, the tasks' targets, the platform circle."""
    start_raw = ref.raw("start", "home")
    if start_raw == "home":
        start = dict(robot.home)
    elif isinstance(start_raw, dict):
        start = {
            **robot.home,
            **_joint_values(Table(start_raw, ref.file, ref.path("start"), ref.schema, "reference.start"), robot),
        }
    else:
        raise ref.error("start", 'expected "home" or a table of joint values')
    keyframes = _keyframes(ref, robot)
    targets = read_targets(ref, controller)
    circle = _circle(ref.table("platform_circle"), robot) if ref.has("platform_circle") else None
    ref.finish()
    return start, keyframes, targets, circle


def _keyframes(ref: Table, robot: RobotConfig) -> tuple[tuple[float, dict[str, float]], ...]:
    """[[reference.keyframe]]: (t, joint values), each joint's keys later than its previous one."""
    raw_keys = ref.raw("keyframe", [])
    if not isinstance(raw_keys, list):
        raise ref.error("keyframe", "expected an array of [[reference.keyframe]] tables")
    keyframes = []
    last_t: dict[str, float] = {}
    for k, raw in enumerate(raw_keys, 1):
        kt = Table(raw, ref.file, f"reference.keyframe[{k}]", ref.schema, "reference.keyframe")
        t = kt.number("t")
        values = _joint_values(kt.table("joints"), robot)
        for j in values:
            if t <= last_t.get(j, 0.0):
                raise kt.error("t", f"{t:g} s must be later than the previous key of {j} ({last_t[j]:g} s)")
            last_t[j] = t
        keyframes.append((t, values))
        kt.finish()
    return tuple(keyframes)


def _circle(c: Table, robot: RobotConfig) -> PlatformCircle:
    """[reference.platform_circle] (the robot needs platform joints)."""
    if len(robot.platform_joints) < 2:
        raise c.error("radius", "the robot has no platform joints ([platform] joints in the robot file)")
    circle = PlatformCircle(
        radius=c.number("radius"),
        period=c.number("period"),
        start=c.number("start"),
        ramp=c.number("ramp"),
        end=c.number("end"),
    )
    c.finish()
    return circle


def _counterfactual(analysis: Table) -> tuple[str, ...]:
    """[analysis] counterfactual_without: wrench ids (checked against the events later)."""
    counterfactual = analysis.raw("counterfactual_without", [])
    if not isinstance(counterfactual, list) or not all(isinstance(x, str) for x in counterfactual):
        raise analysis.error("counterfactual_without", "expected an array of wrench ids")
    analysis.finish()
    return tuple(counterfactual)


def _events(top: Table, path: Path, controller: ControllerConfig, robot: RobotConfig) -> tuple[TimedCommand, ...]:
    """[[event]]: the timed commands, sorted by time."""
    raw_events = top.raw("event", [])
    if not isinstance(raw_events, list):
        raise ConfigError(path, "event", "expected an array of [[event]] tables")
    task_names = [t.name for t in controller.tasks]
    events: list[TimedCommand] = []
    for k, raw in enumerate(raw_events, 1):
        events += read_event(Table(raw, path, f"event[{k}]", top.schema, "event"), task_names, robot)
    events.sort(key=lambda e: e.t)
    return tuple(events)


def _check_counterfactual(analysis: Table, counterfactual: tuple[str, ...], events: tuple[TimedCommand, ...]) -> None:
    """Each wrench id of the counterfactual run is one of the scenario's wrenches."""
    wrench_ids = {e.command.id for e in events if isinstance(e.command, ApplyWrench)}
    for wid in counterfactual:
        if wid not in wrench_ids:
            raise analysis.error(
                "counterfactual_without",
                f"{wid!r} is not a wrench of this scenario; wrenches: {', '.join(sorted(wrench_ids)) or 'none'}",
            )


def _default_controller(robot_file: Path, data: dict) -> Path:
    """The controller file a robot file names (``[robot] controller``), else controller.toml beside it."""
    named = data.get("robot", {}).get("controller") if isinstance(data.get("robot"), dict) else None
    candidate = robot_file.parent / (named if isinstance(named, str) else "controller.toml")
    if not candidate.is_file():
        raise ConfigError(
            robot_file,
            "robot.controller",
            f"no controller file {str(candidate)!r}: name one "
            '(controller = "...") or run `srwbc-viz init` to write one',
        )
    return candidate.resolve()
