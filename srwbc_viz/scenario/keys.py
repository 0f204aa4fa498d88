"""The keys of a scenario file, declared once: :func:`srwbc_viz.scenario.load_scenario` and its section
readers read them through this schema, and the configuration reference (``docs/configuration.rst``) is
generated from it. The ``[controller]`` and ``[task.<name>]`` overrides take the controller file's keys
(validated by :mod:`srwbc_viz.control.params`).

Paths inside the file are relative to the file; positions and directions are in the world frame.
"""

from __future__ import annotations

import math

from srwbc_viz.control.params import non_negative, positive
from srwbc_viz.control.transitions import TRANSITIONS
from srwbc_viz.scenario.objects import DEFAULT_RGBA, SHAPES
from srwbc_viz.schema import Computed, Key, Schema

__all__ = ["SCENARIO_FILE"]

_JOINT = "a joint value"

#: The scenario file's keys.
SCENARIO_FILE = Schema(
    "scenario",
    (
        Key("scenario", "table", "What runs: the robot, its controller, for how long."),
        Key("scenario.name", "string", "Short name (the run's name).", Computed("the file's stem")),
        Key("scenario.description", "string", "One line saying what the scenario shows.", ""),
        Key("scenario.duration", "number", "Simulated time.", 10.0, unit="s", allowed="> 0", check=positive),
        Key("scenario.robot", "string (path)", "The robot file.", Computed("static_config/robot.toml")),
        Key("scenario.controller", "string (path)", "The controller file.", Computed("static_config/controller.toml")),
        Key("controller", "table", "Overrides of the controller file's [controller] keys (as listed above).", {}),
        Key("task", "table", "Overrides of the controller file's [[task]] tables, by task name.", {}),
        Key("task.<name>", "table", "Overrides of one task's keys (as listed above)."),
        Key("initial", "table", "The initial state.", {}),
        Key("initial.offset", "table", "Initial joint errors: q(0) = q_ref(0) + offset.", {}),
        Key("initial.offset.<joint>", "number", "Offset of a movable joint.", 0.0, unit="rad or m", allowed=_JOINT),
        Key("reference", "table", "The joint and task references.", {}),
        Key("reference.start", "string or table", 'The start posture: "home" or joint values over home.', "home"),
        Key("reference.start.<joint>", "number", "Start value of a movable joint.", Computed("home"), unit="rad or m"),
        Key(
            "reference.keyframe",
            "array of tables",
            "Joint keyframes: each joint follows a C² curve through the keys that list it, at rest at its first "
            "and last key (list a joint again to hold it).",
            [],
        ),
        Key(
            "reference.keyframe.t",
            "number",
            "Time of the key.",
            unit="s",
            allowed="> 0, increasing for each joint",
            check=positive,
        ),
        Key("reference.keyframe.joints", "table", "Absolute joint values at t."),
        Key("reference.keyframe.joints.<joint>", "number", "Value of a movable joint at t.", unit="rad or m"),
        Key(
            "reference.target",
            "array of tables",
            "Cartesian waypoints of a task: its reference runs C² from its pose at t = 0 through them.",
            [],
        ),
        Key(
            "reference.target.t",
            "number",
            "Time of the waypoint.",
            unit="s",
            allowed="> 0, increasing for each task",
            check=positive,
        ),
        Key("reference.target.task", "string", "The task (one with a pose: a frame task)."),
        Key("reference.target.position", "array of 3 numbers", "Position [x, y, z].", Computed("none"), unit="m"),
        Key("reference.target.rpy", "array of 3 numbers", "Rotation: roll, pitch, yaw.", Computed("none"), unit="rad"),
        Key(
            "reference.target.quaternion",
            "array of 4 numbers",
            "Rotation [w, x, y, z] (instead of rpy; normalised).",
            Computed("none"),
        ),
        Key(
            "reference.platform_circle",
            "table",
            "A circle of the platform's (x, y), yaw fixed (needs platform joints).",
            Computed("none"),
        ),
        Key(
            "reference.platform_circle.radius",
            "number",
            "Radius; the circle starts at the platform's initial position heading +x.",
            unit="m",
            allowed="≥ 0",
            check=non_negative,
        ),
        Key(
            "reference.platform_circle.period",
            "number",
            "Time per revolution at full speed.",
            unit="s",
            allowed="> 0",
            check=positive,
        ),
        Key(
            "reference.platform_circle.start",
            "number",
            "When the motion starts.",
            0.0,
            unit="s",
            allowed="≥ 0",
            check=non_negative,
        ),
        Key(
            "reference.platform_circle.ramp",
            "number",
            "Duration of the speed ramps.",
            1.0,
            unit="s",
            allowed="> 0",
            check=positive,
        ),
        Key(
            "reference.platform_circle.end",
            "number",
            "When the motion stops (inf: never).",
            math.inf,
            unit="s",
            allowed="> 0",
            check=positive,
        ),
        Key("event", "array of tables", "Timed commands: t and exactly one action.", []),
        Key("event.t", "number", "When the command is applied.", unit="s", allowed="≥ 0", check=non_negative),
        Key("event.disable", "string", "Action: disable this task.", Computed("none")),
        Key("event.enable", "string", "Action: enable this task.", Computed("none")),
        Key(
            "event.transition",
            "string",
            "Action: switch the controller's transition mode.",
            Computed("none"),
            choices=TRANSITIONS,
        ),
        Key("event.clear_wrench", "string", "Action: remove the external wrench with this id.", Computed("none")),
        Key("event.threshold", "table", "Action: set a task's threshold.", Computed("none")),
        Key("event.threshold.task", "string", "The task."),
        Key(
            "event.threshold.max_reflected_inertia",
            "number",
            "Its new threshold (validated as the controller file's [[task]] key).",
        ),
        Key(
            "event.wrench",
            "table",
            "Action: a constant external wrench (world axes) on a link; replaces the one with the same id.",
            Computed("none"),
        ),
        Key("event.wrench.id", "string", "The wrench's id (clear_wrench, counterfactual_without)."),
        Key("event.wrench.link", "string", "The link it acts on."),
        Key("event.wrench.force", "array of 3 numbers", "Force (world axes).", [0.0, 0.0, 0.0], unit="N"),
        Key("event.wrench.torque", "array of 3 numbers", "Torque (world axes).", [0.0, 0.0, 0.0], unit="N m"),
        Key(
            "event.wrench.point", "array of 3 numbers", "Point of application (link frame).", [0.0, 0.0, 0.0], unit="m"
        ),
        Key(
            "event.until",
            "number",
            "A wrench event's end: the wrench is cleared then.",
            Computed("never"),
            unit="s",
            allowed="> t",
        ),
        Key("analysis", "table", "What the run's report adds.", {}),
        Key(
            "analysis.counterfactual_without",
            "array of strings",
            "Wrench ids: the scenario is also run without these wrenches (and compared).",
            [],
        ),
        Key("world", "table", "The world around the robot.", {}),
        Key("world.object", "array of tables", "Objects of the world (srwbc_viz.scenario.objects).", []),
        Key("world.object.name", "string", "Unique name (its MuJoCo geom, and body if free)."),
        Key("world.object.shape", "string", "Its shape.", choices=tuple(SHAPES)),
        Key(
            "world.object.size",
            "array of numbers",
            "MuJoCo's size: box half extents (3); sphere radius (1); cylinder, capsule radius and half length "
            "(2); mesh: a scale (3).",
            Computed("required; mesh: [1, 1, 1]"),
            unit="m",
            allowed="> 0",
        ),
        Key(
            "world.object.file",
            "string (path)",
            'A mesh\'s file (shape = "mesh" only; trimesh reads it).',
            Computed("none"),
        ),
        Key("world.object.position", "array of 3 numbers", "Position of the object's frame.", unit="m"),
        Key("world.object.rpy", "array of 3 numbers", "Rotation: roll, pitch, yaw.", Computed("none"), unit="rad"),
        Key(
            "world.object.quaternion", "array of 4 numbers", "Rotation [w, x, y, z] (instead of rpy).", Computed("none")
        ),
        Key("world.object.free", "boolean", "A free body (moves with the simulation) instead of a static part.", False),
        Key(
            "world.object.mass",
            "number",
            "Mass of a free object (inertia from the shape, uniform density); a static one has none.",
            Computed("required if free"),
            unit="kg",
            allowed="> 0",
        ),
        Key(
            "world.object.friction",
            "number",
            "Sliding friction coefficient (MuJoCo's: the larger of the pair's).",
            1.0,
            allowed="≥ 0",
            check=non_negative,
        ),
        Key("world.object.rgba", "array of 4 numbers", "Colour, 0..1.", Computed(str(list(DEFAULT_RGBA)))),
    ),
)
