"""Self-contact in MuJoCo (issue 22): two of the robot's links touching is internal. The pair of wrenches (f on
one link, −f on the other) is drawn, counted and logged as a self-contact, but the controller does not sense it
as an interaction (τ^ext, the collocated task wrenches): compensating it would push the links into each other.
Its generalized force still enters the energy balance, where it does no net work (the pair's relative work,
dissipated by MuJoCo's soft contact)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_limit_level_sim import scenario_file, without_self_collision

from srwbc_viz.config import STATIC_CONFIG
from srwbc_viz.robot.model import RobotModel
from srwbc_viz.scenario import load_scenario
from srwbc_viz.sim.engine import Engine

#: Panda's hand target behind its shoulder, out of reach: the hand and fingers come to press and rub on links 1
#: and 2 (issue 22's (0.1, 0, 0.25) m, tests/test_limit_level_sim.py, ends with no contact at all: the joint-limit
#: level holds the arm before the hand reaches the base; lower, (0.1, 0, 0.1) m, the hand also meets the floor).
PANDA_TARGET = (-0.1, 0.0, 0.3)


def _run(path: Path, steps: int):
    """Step the scenario; per step: (self-contacts, contacts with the world, whether the sensor senses anything,
    max ‖f‖ of a contact, Σ over the self-contacts' links of their force (the pair's forces cancel) [N],
    q̇ᵀτ_self dt [J], the deepest penetration of a self-contact [m]). Returns (engine, those as arrays)."""
    engine = Engine(load_scenario(path))
    m, d = engine.world.model, engine.world.data
    robot = {int(b) for b in engine.world.robot_bodies}
    rows = []
    for _ in range(steps):
        record = engine.step()
        assert not engine.diverged, engine.diverged
        c = record.contacts
        depth = max(
            [
                -k.dist
                for k in d.contact[: d.ncon]
                if {int(m.geom_bodyid[k.geom1]), int(m.geom_bodyid[k.geom2])} <= robot
            ]
            + [0.0]
        )
        internal = c.link_wrench - c.external_wrench
        _q, dq = engine.world.state()
        rows.append(
            (
                c.self_count,
                c.count - c.self_count,
                engine.contact_sensor.active,
                c.max_force,
                float(np.abs(internal[:, :3].sum(axis=0)).max()),
                engine.dt * float(dq @ c.tau_self),
                depth,
            )
        )
    return engine, np.array(rows)


@pytest.fixture(scope="module")
def panda(panda_init) -> Path:
    return panda_init


def test_panda_without_the_self_collision_level_touches_itself_unsensed_and_stays_stable(tmp_path, panda):
    """Panda with MuJoCo's collisions on and init's hierarchy without its self-collision level, the hand sent
    behind the shoulder: the hand touches links 1 and 2 (self-contacts only), the run does not diverge, the
    controller senses nothing (its contact sensor stays off: before, it collocated the pair as external wrenches
    and compensated them, pressing the links 33 mm into each other, now 18.5 mm), the pair's forces cancel, and
    its work on the robot is ≤ 0 (no energy put in: the soft contact dissipates)."""
    controller = tmp_path / "controller.toml"
    controller.write_text(without_self_collision((panda / "controller.toml").read_text()))
    assert 'kind = "self_collision"' not in controller.read_text()
    body = f'[[reference.target]]\nt = 1.5\ntask = "panda_hand_tcp_position"\nposition = {list(PANDA_TARGET)}\n'
    _engine, rows = _run(scenario_file(tmp_path, panda / "robot.toml", controller, body, 3.0), 3000)
    nself, nworld, sensed, fmax, cancel, work, depth = rows.T
    touching = nself > 0
    print(
        f"Panda self-contact: {int(touching.sum())} steps, max force {fmax.max():.1f} N, work {work.sum():.4f} J, "
        f"deepest {depth.max() * 1e3:.1f} mm"
    )
    assert touching.sum() > 500, "the hand should touch the shoulder"
    assert not nworld.any() and not sensed.any(), "a self-contact must not be sensed as an external wrench"
    assert cancel.max() < 1e-9 * max(1.0, fmax.max())
    assert work.sum() < 0.0
    assert depth.max() < 0.025  # (MuJoCo's soft contact of two hulls pressed by the hand's task: 18.5 mm; 33 sensed)


def _hands_midpoint_body(robot: RobotModel) -> str:
    """Targets bringing both hands to their midpoint at home (issue 22's "hands dragged together")."""
    model, data = robot.pin_model, robot.pin_model.createData()
    pin.framesForwardKinematics(model, data, robot.q_home)
    pl = data.oMf[model.getFrameId("left_tcp")].translation
    pr = data.oMf[model.getFrameId("right_tcp")].translation
    mid = [round(float(x), 4) for x in (pl + pr) / 2]
    return "".join(
        f'[[reference.target]]\nt = 1.0\ntask = "{side}_tcp_position"\nposition = {mid}\n\n'
        for side in ("left", "right")
    )


def _hands_run(tmp_path: Path, robot, controller: Path, steps: int = 2500):
    """The default robot in MuJoCo (its shapes, collisions on) with both hands' targets at their midpoint (1 s):
    (the closest distance of the two hands' shapes by coal [m], the run's rows as :func:`_run`)."""
    from srwbc_viz.control.tasks.self_collision import SelfCollisionTask
    from srwbc_viz.robot.collision import pinocchio_geometry

    probe = SelfCollisionTask("probe", 1.0, 1.0, geometry=pinocchio_geometry(robot))
    probe.bind(robot.pin_model, {})
    hands = [p for p, name in enumerate(probe.names) if "left_arm_7" in name and "right_arm_7" in name]
    path = scenario_file(tmp_path, STATIC_CONFIG / "robot.toml", controller, _hands_midpoint_body(robot), steps / 1000)
    engine = Engine(load_scenario(path))
    rows, closest = [], np.inf
    for k in range(steps):
        record = engine.step()
        assert not engine.diverged, engine.diverged
        c = record.contacts
        rows.append((c.self_count, c.count - c.self_count, engine.contact_sensor.active))
        if k % 10 == 0:
            closest = min(closest, float(probe.distances(record.q)[hands].min()))
    return closest, np.array(rows)


def test_the_default_robots_hands_dragged_together_in_mujoco_touch_without_the_level_and_keep_2_cm_with_it(
    tmp_path, robot
):
    """The default robot's hands' targets at their midpoint, MuJoCo's collisions on. Without the self-collision
    level the hands touch (self-contacts, not sensed) and the run stays stable; with the shipped hierarchy they
    keep ≥ 2 cm apart and nothing of the robot touches itself."""
    off = tmp_path / "controller_no_self_collision.toml"
    off.write_text(without_self_collision((STATIC_CONFIG / "controller.toml").read_text()))
    closest_off, rows_off = _hands_run(tmp_path, robot, off)
    closest_on, rows_on = _hands_run(tmp_path, robot, STATIC_CONFIG / "controller.toml")
    print(f"hands dragged together: {closest_off * 1e3:.1f} mm without the level, {closest_on * 1e3:.1f} mm with it")
    assert closest_off <= 0.0 and rows_off[:, 0].sum() > 100, "the hands should touch without the level"
    assert not rows_off[:, 2].any(), "the hands' self-contact must not be sensed"
    assert closest_on >= 0.02 and not rows_on[:, 0].any()
