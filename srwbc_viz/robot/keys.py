"""The keys of a robot file (``robot.toml``), declared once: :func:`srwbc_viz.config.load_robot` reads them
through this schema, and the configuration reference (``docs/configuration.rst``) is generated from it.

Paths inside the file are relative to the file.
"""

from __future__ import annotations

import math

from srwbc_viz.control.params import non_negative, positive
from srwbc_viz.robot.collision import FALLBACKS, MESH_MODES
from srwbc_viz.robot.limits import SWITCHES
from srwbc_viz.robot.urdf import BASES, MIMIC_MODES
from srwbc_viz.schema import Computed, Key, Schema
from srwbc_viz.verify.settings import DEFAULTS as VERIFY_DEFAULTS

__all__ = ["DEFAULT_ARMATURE", "ROBOT_FILE"]

#: Armature of joints no pattern matches, unless ``[robot.armature] default`` says otherwise [kg m² or kg].
DEFAULT_ARMATURE = 0.0

_SWITCH_MEANING = {
    "position": "the URDF's position ranges as MuJoCo's joint stops",
    "effort": "the URDF's efforts as the motors' force ranges",
    "velocity": "the URDF's velocity limits reported (MuJoCo does not enforce them)",
}

#: The robot file's keys.
ROBOT_FILE = Schema(
    "robot.toml",
    (
        Key("robot", "table", "The robot: its URDF and what the URDF does not say."),
        Key("robot.name", "string", "Short name of the robot."),
        Key("robot.urdf", "string (path)", "The URDF, used as it is (never edited)."),
        Key(
            "robot.base",
            "string",
            'The root: "urdf" (as the file says), "fixed" (welded to the world at base_pose), "planar" '
            "(virtual platform_x, platform_y, platform_yaw joints under the root, velocity-controlled).",
            "urdf",
            choices=BASES,
        ),
        Key(
            "robot.base_pose",
            "array of 6 numbers",
            "x, y, z, roll, pitch, yaw of the root (fixed) or of the planar joints' frame and their start "
            '(planar); needs base = "fixed" or "planar".',
            [0.0] * 6,
            unit="m, rad",
            allowed="finite numbers",
        ),
        Key("robot.lock", "array of strings", "fnmatch patterns of joints frozen at home (out of both models).", []),
        Key(
            "robot.mimic",
            "string",
            'Mimic joints: "follow" (an equality constraint in MuJoCo, Pinocchio\'s mimic joints) or "lock".',
            "follow",
            choices=MIMIC_MODES,
        ),
        Key(
            "robot.inertia",
            "string",
            'A moving body with mass but no valid inertia: "error" (one line naming its links) or "placeholder" '
            "(a 2 cm solid sphere).",
            "error",
            choices=("error", "placeholder"),
        ),
        Key("robot.package_dirs", "array of strings", "Folders holding the package:// packages (looked in first).", []),
        Key(
            "robot.controller",
            "string (path)",
            "The robot's default controller file (serve --robot).",
            Computed("controller.toml next to the file"),
        ),
        Key("robot.home", "table", "Home position per movable joint (joints not listed: 0, clipped into limits).", {}),
        Key(
            "robot.home.<joint>",
            "number",
            "Home position of a movable (or locked) joint.",
            Computed("0, clipped into the limits"),
            unit="rad or m",
            allowed="a position",
        ),
        Key("robot.armature", "table", "Rotor inertia per joint, by fnmatch pattern; the first match wins.", {}),
        Key(
            "robot.armature.default",
            "number",
            "Armature of the joints no pattern matches.",
            DEFAULT_ARMATURE,
            unit="kg m² or kg",
            allowed="≥ 0",
            check=non_negative,
        ),
        Key(
            "robot.armature.<pattern>",
            "number",
            "Armature of the movable joints the fnmatch pattern matches (it must match one).",
            Computed("robot.armature.default"),
            unit="kg m² or kg",
            allowed="≥ 0",
            check=non_negative,
        ),
        Key("robot.joint_limits", "table", "The URDF's limits in MuJoCo: switches and overrides.", {}),
        *(
            Key(f"robot.joint_limits.{s}", "boolean", _SWITCH_MEANING[s] + ".", True)
            for s in SWITCHES  # (srwbc_viz.robot.limits declares the switches)
        ),
        Key(
            "robot.joint_limits.override",
            "table",
            "Per fnmatch pattern of movable joints, values replacing the URDF's or switches for those joints; "
            "contradictions (lower > upper, effort ≤ 0) are one line naming the joint.",
            {},
        ),
        Key("robot.joint_limits.override.<pattern>", "table", "The override of the joints the pattern matches."),
        Key(
            "robot.joint_limits.override.<pattern>.lower",
            "number",
            "Lower position limit.",
            Computed("the URDF's"),
            unit="rad or m",
            allowed="a finite number",
            check=math.isfinite,
        ),
        Key(
            "robot.joint_limits.override.<pattern>.upper",
            "number",
            "Upper position limit.",
            Computed("the URDF's"),
            unit="rad or m",
            allowed="a finite number",
            check=math.isfinite,
        ),
        Key(
            "robot.joint_limits.override.<pattern>.velocity",
            "number or boolean",
            "Velocity limit, or false: none reported.",
            Computed("the URDF's"),
            unit="rad/s or m/s",
            allowed="> 0, or true/false",
            check=positive,
        ),
        Key(
            "robot.joint_limits.override.<pattern>.effort",
            "number or boolean",
            "Effort limit (the motor's force range), or false: unbounded.",
            Computed("the URDF's"),
            unit="N m or N",
            allowed="> 0, or true/false",
            check=positive,
        ),
        Key(
            "robot.joint_limits.override.<pattern>.position",
            "boolean",
            "The joints' stops on (true) or off (false).",
            Computed("robot.joint_limits.position"),
        ),
        Key(
            "robot.collision",
            "table",
            "Collision geometry (the URDF's <collision> shapes) in MuJoCo: self-collision, the floor, world objects.",
            {},
        ),
        Key("robot.collision.enabled", "boolean", "The collision shapes on.", True),
        Key(
            "robot.collision.meshes",
            "string",
            'A mesh as its convex hull ("convex") or its bounding box ("box").',
            "convex",
            choices=MESH_MODES,
        ),
        Key(
            "robot.collision.fallback",
            "string",
            'A mesh that cannot be read or is flat: "error" (one line naming link and file) or "box" '
            "(the box around the link's visuals).",
            "error",
            choices=FALLBACKS,
        ),
        Key(
            "robot.collision.srdf",
            "string (path)",
            "An SRDF whose <disable_collisions> pairs are not checked (empty: <stem>.srdf beside the URDF or "
            "../srdf/<stem>.srdf).",
            "",
        ),
        Key(
            "robot.collision.exclude",
            "array of link pairs",
            'Link pairs never checked, e.g. [["torso_1", "torso_2"]] (neighbours never are).',
            [],
        ),
        Key("platform", "table", "The velocity-controlled joints (admittance interface) and their servos.", {}),
        Key(
            "platform.joints",
            "array of strings",
            "Distinct movable joints driven through the admittance interface (the others: torque).",
            Computed("the planar base's joints, else none"),
        ),
        Key(
            "platform.servo_velocity_gain",
            "number or array",
            "Velocity-servo gain, one per platform joint (a number: the same for each).",
            Computed("4000 per translation, 400 per yaw joint"),
            unit="N s/m or N m s/rad",
            allowed="> 0",
            check=positive,
        ),
        Key(
            "platform.servo_position_gain",
            "number",
            "Drift correction of the servo: v_cmd = v_adm + gain (q_adm − q).",
            20.0,
            unit="1/s",
            allowed="≥ 0",
            check=non_negative,
        ),
        Key(
            "platform.servo_force_feedforward",
            "boolean",
            "The servo's command also carries the admittance's force (v_cmd + τ_p/k_v) instead of building it up "
            "from a velocity error; off: the paper's runs.",
            False,
        ),
        Key("limits", "table", "Divergence bounds: a run stops when one is exceeded.", {}),
        Key(
            "limits.max_torque",
            "number",
            "Bound on any commanded joint torque or force.",
            5000.0,
            unit="N m or N",
            allowed="> 0",
            check=positive,
        ),
        Key(
            "limits.max_velocity",
            "number",
            "Bound on any joint velocity.",
            25.0,
            unit="rad/s or m/s",
            allowed="> 0",
            check=positive,
        ),
        Key(
            "verify",
            "table",
            "Sizes and thresholds of `srwbc-viz verify` (docs/verify.md), each overriding the default derived for "
            "the robot; read and checked by srwbc_viz/verify/settings.py (its report prints every choice).",
            {},
        ),
        *(
            Key(
                f"verify.{name}",
                "array of strings" if isinstance(default, list) else "number",
                meaning,
                default,
                unit=unit,
            )
            for name, (default, unit, meaning) in VERIFY_DEFAULTS.items()
        ),
    ),
)
