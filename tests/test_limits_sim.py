"""Joint limits in the simulation (issue 21): the URDF's ranges are MuJoCo's joint stops and its efforts the
motors' force ranges; robot.toml switches and overrides them; contradictions are one line naming the joint."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from srwbc_viz.config import STATIC_CONFIG, load_robot
from srwbc_viz.errors import ConfigError
from srwbc_viz.robot.model import RobotModel
from srwbc_viz.sim.world import World

ROBOT = (STATIC_CONFIG / "robot.toml").read_text()


def _unlimited(folder) -> str:
    """The shipped controller.toml without its joint-limit level and torque limits (the simulation's stops and
    motors are what these tests are about; the controller's limits: tests/test_limit_level_sim.py)."""
    from test_limit_level_sim import without_limits

    path = folder / "controller_unlimited.toml"
    path.write_text(without_limits((STATIC_CONFIG / "controller.toml").read_text()))
    return str(path)


def _robot(tmp_path, override: str = "", switches: str = "") -> RobotModel:
    text = ROBOT.replace("../models/", str(STATIC_CONFIG.parent / "models") + "/")
    text += f"\n[robot.joint_limits]\n{switches}\n[robot.joint_limits.override]\n{override}"
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return RobotModel(load_robot(path))


def test_mujoco_has_the_urdf_ranges_and_efforts():
    """Every bounded joint of the default robot is a limited MuJoCo joint with the URDF's range (radians, not
    degrees); every torque motor's force range is its joint's URDF effort; the platform servos are as before."""
    import mujoco

    robot = RobotModel.load()
    world = World(robot)
    m = world.model
    limits = robot.config.joint_limits
    for j in robot.joint_names:
        k = m.joint(j).id
        assert m.jnt_limited[k] == 1
        assert tuple(m.jnt_range[k]) == (limits[j].lower, limits[j].upper)
    for j in world.torque_joints:
        a = m.actuator(f"motor_{j}").id
        assert m.actuator_forcelimited[a] == 1
        assert tuple(m.actuator_forcerange[a]) == (-limits[j].effort, limits[j].effort)
    for j in world.platform_joints:
        assert m.actuator_forcelimited[m.actuator(f"servo_{j}").id] == 0
    del mujoco


def test_the_motor_gives_at_most_its_effort():
    """A commanded torque beyond a joint's effort is applied clipped to it (MuJoCo's actuator force read back)."""
    robot = RobotModel.load()
    world = World(robot)
    world.set_state(robot.q_home, np.zeros(robot.n))
    tau = np.zeros(robot.n)
    j = "left_arm_2"
    effort = robot.config.joint_limits[j].effort
    tau[robot.index(j)] = 3.0 * effort
    world.step(tau, np.zeros(len(world.platform_joints)))
    applied = world.data.actuator_force[world.model.actuator(f"motor_{j}").id]
    assert applied == pytest.approx(effort)


def test_switches_and_overrides(tmp_path):
    robot = _robot(
        tmp_path,
        override='"left_arm_*" = { effort = 77.0 }\n"left_arm_2" = { effort = 11.0, lower = -1.0 }\n'
        '"right_arm_7" = { position = false }\n',
    )
    lim = robot.config.joint_limits
    assert lim["left_arm_1"].effort == 77.0
    assert lim["left_arm_2"].effort == 77.0  # the first pattern that sets a key wins
    assert lim["left_arm_2"].lower == -1.0
    assert not lim["right_arm_7"].bounded and lim["right_arm_6"].bounded
    world = World(robot)
    assert world.model.jnt_limited[world.model.joint("right_arm_7").id] == 0
    robot = _robot(tmp_path, switches="position = false\neffort = false\nvelocity = true\n")
    world = World(robot)
    assert not world.model.jnt_limited.any() and not world.model.actuator_forcelimited.any()


@pytest.mark.parametrize(
    "override, key, words",
    [
        ('"torso_2" = { lower = 2.0 }\n', "robot.joint_limits.override", "joint 'torso_2': lower limit 2 > upper"),
        ('"torso_2" = { effort = 0.0 }\n', "robot.joint_limits.override.torso_2.effort", "> 0"),
        ('"torso_2" = { effort = -5.0 }\n', "robot.joint_limits.override.torso_2.effort", "> 0"),
        ('"wrist_*" = { effort = 5.0 }\n', "robot.joint_limits.override.wrist_*", "matches no movable joint"),
        ('"torso_2" = { stiffness = 5.0 }\n', "robot.joint_limits.override.torso_2.stiffness", "allowed: lower"),
        ('"torso_2" = { position = 1.0 }\n', "robot.joint_limits.override.torso_2.position", "true or false"),
    ],
)
def test_contradicting_limits_are_one_line_naming_the_joint(tmp_path, override, key, words):
    with pytest.raises(ConfigError) as err:
        _robot(tmp_path, override=override)
    message = str(err.value)
    assert "\n" not in message
    assert f": {key}: " in message and words in message, message


def test_continuous_joints_stay_unbounded():
    from srwbc_viz.robot.limits import JointLimit, JointLimits

    lim = JointLimits.build({"wheel": JointLimit(-math.inf, math.inf, 3.0, 10.0)})
    assert not lim["wheel"].bounded and lim["wheel"].effort_limited
    assert lim.outside({"wheel": 1e9}) == []


def test_a_hard_push_is_applied_within_the_motors_efforts():
    """A 300 N push down on the left hand makes a controller without torque limits ask more than some joints'
    efforts; MuJoCo's motors apply at most their effort, every step."""
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim import commands as C
    from srwbc_viz.sim.engine import Engine

    engine = Engine(load_scenario("free"))
    engine.controller.set_torque_limits(
        False
    )  # (on as shipped: tests/test_limit_level_sim.py) a controller that asks more
    limits = engine.robot.config.joint_limits
    effort = np.array([limits[j].effort for j in engine.world.torque_joints])
    engine.apply(C.ApplyWrench("push", "left_tcp", (0.0, 0.0, -300.0)))
    asked = applied = 0.0
    for _ in range(1500):
        record = engine.step()
        asked = max(asked, float(np.max(np.abs(record.tau[engine.upper_idx]) / effort)))
        applied = max(applied, float(np.max(np.abs(engine.world.data.actuator_force[engine.world.motor_act]) / effort)))
    assert engine.diverged is None
    assert asked > 1.05  # the commanded torque, beyond the motors
    assert applied <= 1.0 + 1e-12


#: MuJoCo's joint stops are soft (its default solref: a 20 ms time constant): under a motor's full effort a
#: joint goes ~5 mrad past its range.
STOP_SOFTNESS = 0.01  # [rad]


#: MuJoCo's contacts are soft too: a link pressed on another sinks in by a fraction of a millimetre.
MAX_PENETRATION = 0.005  # [m]


@pytest.mark.parametrize("collision", [True, False], ids=["collision on", "collision off"])
@pytest.mark.parametrize("target", [(0.35, -0.2, 1.1), (-0.3, 0.2, 1.2)], ids=["across the body", "behind"])
def test_an_awkward_target_ends_at_the_stops_not_past_them(tmp_path, target, collision):
    """The left hand's target across the body or behind the robot: without joint stops they are reached by
    driving left_arm_2 (0.37 rad) or torso_2 and left_arm_4 (0.41, 0.33 rad) past their URDF limits; with the
    stops every joint stays within its range (+ the stops' softness).

    With collision geometry (the default) no link ends inside another (MuJoCo's deepest contact < 5 mm); across
    the body the left forearm comes to rest on the torso, and the hand ends within 5 cm of the target (4.0 cm:
    the controller senses the torso's push on the forearm as an external wrench and compensates it, as any
    contact; 1.4 cm before contact was sensed). Without it the hand stops short (> 5 cm) with the forearm 8 cm
    deep in the torso, as before collision geometry existed; behind the robot it stops short either way."""
    from srwbc_viz.robot.init_collision import home_contacts
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.engine import Engine

    robot_toml = tmp_path / "robot.toml"
    text = ROBOT.replace("../models/", str(STATIC_CONFIG.parent / "models") + "/")
    robot_toml.write_text(text if collision else text + "\n[robot.collision]\nenabled = false\n")
    scenario = tmp_path / "awkward.toml"
    # the shipped controller without its limit levels and torque limits: the simulation's stops and contacts are
    # tested here (the controller's levels in MuJoCo: test_limit_level_sim.py, test_task_self_collision.py)
    controller = tmp_path / "controller.toml"
    blocks = Path(_unlimited(tmp_path)).read_text().split("[[task]]")
    controller.write_text("[[task]]".join(b for b in blocks if 'kind = "self_collision"' not in b))
    scenario.write_text(
        f'[scenario]\nname = "awkward"\ndescription = "left hand target {target}"\nduration = 5.0\n'
        f'robot = "{robot_toml}"\ncontroller = "{controller}"\n\n'
        f'[[reference.target]]\nt = 3.0\ntask = "left_tcp_position"\nposition = {list(target)}\n'
    )
    sc = load_scenario(scenario)
    engine = Engine(sc)
    world = engine.world
    qs = []
    for _ in range(5000):
        engine.step()
        qs.append(world.state()[0])
    assert not engine.diverged
    robot = world.robot
    limits = robot.config.joint_limits
    q = np.asarray(qs)
    for j in robot.joint_names:
        k = robot.index(j)
        assert limits[j].lower - STOP_SOFTNESS <= q[:, k].min() and q[:, k].max() <= limits[j].upper + STOP_SOFTNESS, j
    error = np.linalg.norm(world.link_pose("left_tcp")[0] - np.asarray(target))
    across = target[1] < 0
    if collision:
        m, d = world.model, world.data
        assert all(d.contact[k].dist > -MAX_PENETRATION for k in range(d.ncon))
        resting = {
            (m.body(m.geom_bodyid[c.geom1]).name, m.body(m.geom_bodyid[c.geom2]).name) for c in d.contact[: d.ncon]
        }
        if across:
            assert ("torso_2_link", "left_arm_4_link") in resting and error < 0.05
        else:
            assert error > 0.05  # the unreachable part is left
    else:
        assert error > 0.05
        checked = RobotModel.load()  # (its pairs, to measure how deep the arm went)
        deepest = min((dist for _, _, dist in home_contacts(checked, q[-1], 0.0)), default=0.0)
        if across:
            assert deepest < -0.05


def test_the_log_has_the_commanded_torque_beside_the_applied_one(tmp_path):
    """A scenario's 300 N push: log.npz holds τ as commanded (beyond some efforts) and as the motors applied it
    (never beyond), and metrics.json the largest |τ|/effort per joint."""
    import json

    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.headless import run_scenario

    scenario = tmp_path / "push.toml"
    scenario.write_text(
        '[scenario]\nname = "push"\ndescription = "300 N down on the left hand"\nduration = 2.0\n'
        f'robot = "{STATIC_CONFIG / "robot.toml"}"\ncontroller = "{_unlimited(tmp_path)}"\n\n'
        '[[event]]\nt = 0.2\nwrench = { id = "push", link = "left_tcp", force = [0.0, 0.0, -300.0] }\nuntil = 1.7\n'
    )
    sc = load_scenario(scenario)
    log, _metrics = run_scenario(sc, tmp_path / "out", progress=False, figures=False)
    robot = RobotModel(sc.robot)
    limits = robot.config.joint_limits
    upper = [robot.index(j) for j in robot.joint_names if j not in sc.robot.platform_joints]
    effort = np.array([limits[robot.joint_names[k]].effort for k in upper])
    commanded, applied = np.asarray(log["tau"])[:, upper], np.asarray(log["tau_applied"])[:, upper]
    assert np.max(np.abs(commanded) / effort) > 1.05
    assert np.max(np.abs(applied) / effort) <= 1.0 + 1e-12
    inside = np.abs(commanded) <= effort
    assert np.array_equal(applied[inside], commanded[inside])  # unclipped: exactly what was commanded
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert max(saved["max_effort_ratio"]) == pytest.approx(float(np.max(np.abs(commanded) / effort)))


def test_the_controllers_bands_sit_inside_robot_toml_ranges_and_check_prints_them(tmp_path, capsys):
    """robot.toml narrows left_arm_2's range to [1.0, 1.7] (URDF [−2, 2]): the Pinocchio model the controller is
    built on carries it, so the joint-limit level's bands lie inside the narrowed range, where MuJoCo's stop is;
    an effort override reaches the model's effortLimit too; `srwbc-viz check` prints the narrowed range."""
    from srwbc_viz.cli import main
    from srwbc_viz.config import load_controller
    from srwbc_viz.control import Controller

    robot = _robot(tmp_path, override='"left_arm_2" = { lower = 1.0, upper = 1.7, effort = 90.0 }\n')
    k = robot.index("left_arm_2")
    pm = robot.pin_model
    assert (pm.lowerPositionLimit[k], pm.upperPositionLimit[k], pm.effortLimit[k]) == (1.0, 1.7, 90.0)
    world = World(robot)
    assert tuple(world.model.jnt_range[world.model.joint("left_arm_2").id]) == (1.0, 1.7)  # the stop
    cfg = load_controller(robot=robot.config)
    tasks = tuple(t for t in cfg.tasks if t.kind == "joint_limits" or not t.kind_class.needs_geometry)
    ctrl = Controller.from_config(pm, dataclasses.replace(cfg, tasks=tasks))
    task = next(t for t in ctrl.tasks if t.kind == "joint_limits")
    j = task.joints.index("left_arm_2")
    band = task.band_ratio * 0.7  # of the narrowed span
    assert task.band[j] == pytest.approx(band)
    assert 1.0 < task.lower_edge[j] < task.upper_edge[j] < 1.7
    assert task.lower_edge[j] - task.band[j] == pytest.approx(1.0) and task.upper_edge[j] + task.band[j] == 1.7
    untouched = task.joints.index("left_arm_4")
    assert task.lower_edge[untouched] - task.band[untouched] == pytest.approx(-2.0)  # the URDF's, as before
    scenario = tmp_path / "narrowed.toml"
    scenario.write_text(
        '[scenario]\nname = "narrowed"\ndescription = "a narrowed range"\nduration = 1.0\n'
        f'robot = "{tmp_path / "robot.toml"}"\ncontroller = "{STATIC_CONFIG / "controller.toml"}"\n'
    )
    main(["check", str(scenario)])
    out = capsys.readouterr().out
    line = f"left_arm_2 1 … 1.7 (URDF -2 … 2), bands {band:.3g} wide: free {1 + band:.4g} … {1.7 - band:.4g}"
    assert f"joint-limit level 'joint_limits': ranges from robot.toml: {line}" in out, out
