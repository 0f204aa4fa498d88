"""The tables of a scenario file that become commands and waypoints: ``[[event]]`` (timed commands) and
``[[reference.target]]`` (a task's Cartesian waypoints)."""

from __future__ import annotations

import math

import numpy as np

from srwbc_viz.config import TRANSITIONS, ControllerConfig, RobotConfig, Table
from srwbc_viz.control.params import TASK_PARAMETERS
from srwbc_viz.scenario.spec import TimedCommand, Waypoint
from srwbc_viz.sim.commands import ApplyWrench, ClearWrench, SetEnabled, SetThreshold, SetTransition

__all__ = ["read_event", "read_rotation", "read_targets", "read_vector"]


def read_targets(ref: Table, controller: ControllerConfig) -> dict[str, tuple[Waypoint, ...]]:
    """[[reference.target]]: t, task, and position = [x, y, z] and/or rpy = [roll, pitch, yaw] or
    quaternion = [w, x, y, z] (world frame)."""
    from srwbc_viz.control import Task

    raw = ref.raw("target", [])
    if not isinstance(raw, list):
        raise ref.error("target", "expected an array of [[reference.target]] tables")
    specs = {t.name: t for t in controller.tasks}
    out: dict[str, list[Waypoint]] = {}
    for k, item in enumerate(raw, 1):
        tt = Table(item, ref.file, f"reference.target[{k}]", ref.schema, "reference.target")
        t = tt.number("t")
        task = tt.string("task")
        if task not in specs:
            raise tt.error("task", f"{task!r} is not a task; tasks: {', '.join(specs)}")
        if Task.from_spec(specs[task]).reference_from_pose(np.zeros(3), np.eye(3)) is None:
            raise tt.error("task", f"task {task!r} ({specs[task].kind}) has no pose to target; give it joint keyframes")

        position = _vector(tt, "position", 3)
        rotation = read_rotation(tt)
        if position is None and rotation is None:
            raise tt.error("t", "a target needs position = [x, y, z] and/or rpy = [...] or quaternion = [...]")
        previous = out.get(task, [])
        if previous and t <= previous[-1].t:
            raise tt.error("t", f"{t:g} s must be later than the previous target of {task} ({previous[-1].t:g} s)")
        tt.finish()
        out.setdefault(task, []).append(
            Waypoint(
                t,
                None if position is None else tuple(float(v) for v in position),
                None if rotation is None else tuple(tuple(float(v) for v in row) for row in rotation),
            )
        )
    return {task: tuple(ws) for task, ws in out.items()}


_ACTIONS = ("disable", "enable", "wrench", "clear_wrench", "threshold", "transition")


def read_event(e: Table, tasks: list[str], robot: RobotConfig) -> list[TimedCommand]:
    t = e.number("t")
    actions = [a for a in _ACTIONS if e.has(a)]
    if len(actions) != 1:
        raise e.error("t", f"an event needs exactly one action of {', '.join(_ACTIONS)}; got {actions or 'none'}")
    action = actions[0]

    def task_name(key: str, value) -> str:
        if value not in tasks:
            raise e.error(key, f"{value!r} is not a task; tasks: {', '.join(tasks)}")
        return value

    out: list[TimedCommand] = []
    if action in ("disable", "enable"):
        out.append(TimedCommand(t, SetEnabled(task_name(action, e.string(action)), action == "enable")))
    elif action == "transition":
        out.append(TimedCommand(t, SetTransition(e.string("transition", choices=TRANSITIONS))))
    elif action == "clear_wrench":
        out.append(TimedCommand(t, ClearWrench(e.string("clear_wrench"))))
    elif action == "threshold":
        th = e.table("threshold")
        task = task_name("threshold.task", th.string("task"))
        value = th.raw("max_reflected_inertia")
        with th.attributing():  # the task parameter's own validation (the same as the controller file's)
            value = TASK_PARAMETERS["max_reflected_inertia"].validate(value)
        th.finish()
        out.append(TimedCommand(t, SetThreshold(task, value)))
    else:
        w = e.table("wrench")
        wid = w.string("id")
        link = w.string("link")
        if link not in robot.description.links:
            raise w.error("link", f"{link!r} is not a link; links: {', '.join(robot.description.links)}")

        def vec(key: str) -> tuple[float, float, float]:
            value = w.raw(key, [0.0, 0.0, 0.0])
            if not isinstance(value, list) or len(value) != 3:
                raise w.error(key, "expected 3 numbers")
            return tuple(_checked(w, key, v) for v in value)

        cmd = ApplyWrench(wid, link, vec("force"), vec("torque"), vec("point"))
        w.finish()
        out.append(TimedCommand(t, cmd))
        if e.has("until"):
            until = e.number("until", check=lambda x: x > t, allowed=f"> t = {t:g} [s]")
            out.append(TimedCommand(until, ClearWrench(wid)))
    if action != "wrench" and e.has("until"):
        raise e.error("until", "only wrench events have an end time")
    e.finish()
    return out


def read_rotation(table: Table) -> np.ndarray | None:
    """An optional rotation: rpy = [roll, pitch, yaw] [rad] (URDF's fixed axes) or quaternion = [w, x, y, z]."""
    from srwbc_viz.robot.urdf import rpy_matrix

    rpy, quat = _vector(table, "rpy", 3), _vector(table, "quaternion", 4)
    if rpy is not None and quat is not None:
        raise table.error("quaternion", "give rpy or quaternion, not both")
    if rpy is not None:
        return rpy_matrix(*rpy)
    if quat is None:
        return None
    norm = np.linalg.norm(quat)
    if norm == 0:
        raise table.error("quaternion", "the quaternion is zero")
    w, x, y, z = quat / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def read_vector(table: Table, key: str, size: int, positive: bool = False) -> np.ndarray | None:
    """An optional array of ``size`` finite numbers (``positive``: each > 0)."""
    value = table.raw(key, None)
    if value is None:
        return None
    if not isinstance(value, list) or len(value) != size:
        raise table.error(key, f"expected {size} numbers" + (" > 0" if positive else ""))
    out = np.array([_checked(table, key, v) for v in value])
    if positive and not np.all(out > 0):
        raise table.error(key, f"expected {size} numbers > 0, got {value}")
    return out


_vector = read_vector


def _checked(table: Table, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise table.error(key, f"expected finite numbers, got {value!r}")
    return float(value)
