"""Configuration loading: the defaults load, and every kind of mistake gives one line naming the file,
the key and what is allowed."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from srwbc_viz.config import STATIC_CONFIG, load_controller, load_robot
from srwbc_viz.errors import ConfigError

CONTROLLER = (STATIC_CONFIG / "controller.toml").read_text()
ROBOT = (STATIC_CONFIG / "robot.toml").read_text()


def test_defaults_are_the_papers_hierarchy(controller_config):
    """Section V: six levels, m = 3, 3, 3, 3, 3, 20, δ = sqrt([0.04, 0.04, 1, 0.04, 1, 0.1]), h = 0.4 δ,
    Table I gains, impedance-only posture."""
    cfg = controller_config
    assert [t.dim for t in cfg.tasks] == [3, 3, 3, 3, 3, 20]
    deltas = [1 / t.max_reflected_inertia**0.5 for t in cfg.tasks]
    assert deltas == pytest.approx([0.04**0.5, 0.04**0.5, 1.0, 0.04**0.5, 1.0, 0.1**0.5])
    assert all(t.activation_width_ratio == 0.4 for t in cfg.tasks)
    assert cfg.tasks[0].stiffness == (400, 400, 100) and cfg.tasks[0].damping == (100, 100, 40)
    assert cfg.tasks[1].stiffness == (1000,) * 3 and cfg.tasks[2].damping == (30,) * 3
    posture = cfg.tasks[5]
    assert posture.stiffness[:3] == (200, 200, 50) and set(posture.stiffness[3:]) == {150}
    assert posture.damping[:3] == (50, 50, 20) and set(posture.damping[3:]) == {20}
    assert posture.impedance_only and not any(t.impedance_only for t in cfg.tasks[:5])


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _robot_file(tmp_path: Path, text: str = ROBOT) -> Path:
    urdf = (STATIC_CONFIG / "../models/justin_like/justin_like.urdf").resolve()
    return _write(tmp_path, "robot.toml", text.replace("../models/justin_like/justin_like.urdf", str(urdf)))


# (the shipped controller.toml: task[1] is the joint-limit level, task[2] the self-collision level, the paper's
# six levels are task[3] to task[8])
CONTROLLER_CASES = [
    ("unknown key", ("dt = 0.001", "dt = 0.001\nspeed = 2"), "controller.speed", "allowed keys here"),
    ("wrong type", ("dt = 0.001", 'dt = "fast"'), "controller.dt", "expected a number"),
    (
        "out of range",
        ("activation_width_ratio = 0.4", "activation_width_ratio = 1.5"),
        "controller.activation_width_ratio",
        "0 < h/δ < 1",
    ),
    ("bad choice", ('transition = "smooth"', 'transition = "soft"'), "controller.transition", "'smooth'"),
    (
        "dimension",
        ("stiffness = [400.0, 400.0, 100.0]", "stiffness = [400.0, 400.0]"),
        "task[3].stiffness",
        "expected 3 numbers",
    ),
    ("frame name", ('frame = "right_tcp"', 'frame = "right_hand"'), "task[4].frame", "links: "),
    ("task kind", ('kind = "rotation"', 'kind = "orientation"'), "task[5].kind", "'posture'"),
    (
        "negative threshold",
        ("max_reflected_inertia = 10.0", "max_reflected_inertia = -1.0"),
        "task[8].max_reflected_inertia",
        "> 0",
    ),
    (
        "posture gain joint",
        ("platform_yaw = 50.0 }", "platform_yaw = 50.0, nose = 1.0 }"),
        "task[8].stiffness.nose",
        "not a joint",
    ),
    ("nsc needs posture last", ("null_space_compliance = false", "null_space_compliance = true"), None, None),
]


@pytest.mark.parametrize("what, change, key, allowed", CONTROLLER_CASES, ids=[c[0] for c in CONTROLLER_CASES])
def test_controller_config_errors_name_file_key_and_allowed(tmp_path, what, change, key, allowed):
    robot = load_robot(_robot_file(tmp_path))
    old, new = change
    assert old in CONTROLLER
    if key is None:  # a valid change: null-space compliance with the posture task last is accepted
        cfg = load_controller(_write(tmp_path, "c.toml", CONTROLLER.replace(old, new, 1)), robot)
        assert cfg.params.null_space_compliance
        text = CONTROLLER.replace(old, new, 1)
        text = text[: text.index('[[task]]\nname = "posture"')]
        key, allowed = "controller.null_space_compliance", "posture task on the lowest level"
    else:
        text = CONTROLLER.replace(old, new, 1)
    path = _write(tmp_path, "c.toml", text)
    with pytest.raises(ConfigError) as err:
        load_controller(path, robot)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {key}: "), message
    assert allowed in message, message


ROBOT_CASES = [
    (
        "armature pattern",
        ('"*_arm_5" = 0.15', '"*_elbow" = 0.15'),
        "robot.armature.*_elbow",
        "matches no movable joint",
    ),
    ("home joint", ("left_arm_6 = 0.5", "left_wrist = 0.5"), "robot.home.left_wrist", "not a movable joint"),
    (
        "urdf missing",
        ('urdf = "../models/justin_like/justin_like.urdf"', 'urdf = "nothing.urdf"'),
        "robot.urdf",
        "does not exist",
    ),
    ("syntax", ("[robot.home]", "[robot.home"), "(syntax)", ""),
]


@pytest.mark.parametrize("what, change, key, allowed", ROBOT_CASES, ids=[c[0] for c in ROBOT_CASES])
def test_robot_config_errors(tmp_path, what, change, key, allowed):
    old, new = change
    assert old in ROBOT
    text = ROBOT.replace(old, new, 1)
    path = _write(tmp_path, "robot.toml", text) if what == "urdf missing" else _robot_file(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    message = str(err.value)
    assert re.match(rf"{re.escape(str(path))}: {re.escape(key)}: .*{re.escape(allowed)}", message), message


# -------------------------------------------------------------------------- the declared keys (schema)

SHIPPED_ROBOTS = [STATIC_CONFIG / "robot.toml", *sorted((STATIC_CONFIG.parent / "models").glob("*/robot.toml"))]
SHIPPED_SCENARIOS = sorted((STATIC_CONFIG / "scenarios").glob("*.toml"))


def test_every_key_of_the_shipped_files_is_declared():
    from srwbc_viz.config import read_toml
    from srwbc_viz.robot.keys import ROBOT_FILE
    from srwbc_viz.scenario.keys import SCENARIO_FILE

    assert SHIPPED_SCENARIOS
    for path in SHIPPED_ROBOTS:
        assert ROBOT_FILE.undeclared(read_toml(path)) == [], path
    for path in SHIPPED_SCENARIOS:
        assert SCENARIO_FILE.undeclared(read_toml(path)) == [], path
    # (the check sees an undeclared key at any depth: in a table, a <pattern> table, an array of tables)
    data = {"robot": {"nam": 1, "joint_limits": {"override": {"a*": {"lowr": 0}}}}, "platform": {}}
    assert ROBOT_FILE.undeclared(data) == ["robot.nam", "robot.joint_limits.override.a*.lowr"]
    events = {"event": [{"t": 1}, {"t": 2, "wrench": {"forse": 1}}]}
    assert SCENARIO_FILE.undeclared(events) == ["event[2].wrench.forse"]


def test_the_loader_cannot_read_a_key_its_schema_does_not_declare():
    from srwbc_viz.robot.keys import ROBOT_FILE
    from srwbc_viz.schema import Table, UndeclaredKey

    robot = Table({"robot": {"speed": 1}}, Path("robot.toml"), "", ROBOT_FILE).table("robot")
    with pytest.raises(UndeclaredKey, match=r"robot\.speed is read by the loader but not declared"):
        robot.raw("speed")
    with pytest.raises(UndeclaredKey, match=r"robot\.mimic: the loader.s default"):  # (not the declared one)
        robot.string("mimic", "lock")
    assert robot.string("mimic") == "follow"  # the declared default


def test_every_declared_robot_key_is_read_with_its_declared_default(tmp_path):
    """A file that writes every robot key with a plain default as that default loads as the file without them,
    and the loaded values are the declared defaults (declaration and loader agree both ways)."""
    from srwbc_viz.robot.keys import ROBOT_FILE
    from srwbc_viz.schema import REQUIRED, Computed, toml_value

    tables: dict[str, list[str]] = {}
    written: list[str] = []
    for key in ROBOT_FILE.keys.values():
        if key.is_table or "<" in key.path or key.default is REQUIRED or isinstance(key.default, Computed):
            continue
        if key.path == "robot.base_pose":  # (refused with base = "urdf": a pose needs a fixed or planar base)
            continue
        tables.setdefault(key.parent, []).append(f"{key.name} = {toml_value(key.default)}")
        written.append(key.path)
    assert set(tables) == {
        "robot",
        "robot.armature",
        "robot.joint_limits",
        "robot.collision",
        "platform",
        "limits",
        "verify",
    }
    given = "|".join(key.split(".")[-1] for key in written if key.startswith(("platform.", "limits.")))
    text = re.sub(rf"^({given}) = .*\n", "", ROBOT, flags=re.M)  # (the shipped file's, written again below)
    for name in ("robot", "robot.armature", "platform", "limits"):
        assert f"[{name}]\n" in text, name
        text = text.replace(f"[{name}]\n", f"[{name}]\n" + "\n".join(tables.pop(name)) + "\n", 1)
    for name, lines in tables.items():
        text += f"\n[{name}]\n" + "\n".join(lines) + "\n"
    data = tomllib.loads(text)
    for path in written:
        table = data
        for part in path.split("."):
            assert part in table, (path, text)
            table = table[part]
    (tmp_path / "shipped").mkdir()
    with_defaults = load_robot(_robot_file(tmp_path, text))
    shipped = load_robot(_robot_file(tmp_path / "shipped", ROBOT))
    assert with_defaults.armature == shipped.armature and with_defaults.collision == shipped.collision
    assert with_defaults.joint_limits == shipped.joint_limits
    assert (
        (with_defaults.max_torque, with_defaults.max_velocity)
        == (5000.0, 25.0)
        == (
            ROBOT_FILE.keys["limits.max_torque"].default,
            ROBOT_FILE.keys["limits.max_velocity"].default,
        )
    )
    assert with_defaults.servo_position_gain == ROBOT_FILE.keys["platform.servo_position_gain"].default
    assert (with_defaults.base, with_defaults.mimic, with_defaults.servo_force_feedforward) == ("urdf", "follow", False)
    # [verify] is read by verify's own settings: each declared default is the value it takes from the file
    from srwbc_viz.verify.settings import read_settings

    written_verify = read_settings(_robot_file(tmp_path, text)).values
    assert {k: ROBOT_FILE.keys[f"verify.{k}"].default for k in written_verify} == written_verify
