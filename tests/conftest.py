"""Shared fixtures: the default robot, controllers built from the default config, random states."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from srwbc_viz.config import load_controller, load_robot
from srwbc_viz.control import Controller
from srwbc_viz.perf.bench import example_robot_data_dir
from srwbc_viz.robot.model import RobotModel

#: The robots of a pip-installed example-robot-data (the test extra has it), or None.
ROBOTS_DIR = example_robot_data_dir()


@pytest.fixture(scope="session")
def panda_init(tmp_path_factory):
    """Panda through ``srwbc-viz init`` (its folder: robot.toml, controller.toml with the limit levels), made once
    for the session; tests write their own files into it, under names of their own, and never change init's."""
    if ROBOTS_DIR is None:
        pytest.skip("needs example-robot-data (the test extra has it)")
    from srwbc_viz.robot.init import init_robot

    folder = tmp_path_factory.mktemp("panda_init") / "panda"
    init_robot(ROBOTS_DIR / "panda_description/urdf/panda.urdf", folder)
    return folder


@pytest.fixture(scope="session")
def robot_config():
    return load_robot()


@pytest.fixture(scope="session")
def robot(robot_config) -> RobotModel:
    return RobotModel(robot_config)


@pytest.fixture(scope="session")
def shipped_controller_config(robot_config):
    """static_config/controller.toml as shipped: the joint-limit level on top, the self-collision level below
    it, torque limits on."""
    return load_controller(robot=robot_config)


@pytest.fixture(scope="session")
def controller_config(shipped_controller_config):
    """The paper's six-level hierarchy (Section V): the shipped config without its limit levels (joint limits,
    self-collision: it needs the robot's collision geometry) and with torque limits off. Those levels act on
    nothing in these tests' states; their own tests add them (tests/test_task_joint_limits.py,
    tests/test_torque_limits.py, tests/test_limit_level_sim.py, tests/test_task_self_collision.py)."""
    cfg = shipped_controller_config
    return dataclasses.replace(
        cfg,
        tasks=tuple(t for t in cfg.tasks if t.kind != "joint_limits" and not t.kind_class.needs_geometry),
        params=dataclasses.replace(cfg.params, torque_limits=False),
    )


@pytest.fixture()
def make_controller(robot, controller_config):
    """Controller from the default config with overrides.

    ``tasks={name: {field: value}}`` replaces TaskSpec fields, other keywords replace
    ControllerParams fields.
    """

    def make(tasks: dict | None = None, **controller_fields) -> Controller:
        cfg = controller_config
        new_tasks = [dataclasses.replace(t, **(tasks or {}).get(t.name, {})) for t in cfg.tasks]
        params = dataclasses.replace(cfg.params, **controller_fields)
        cfg = dataclasses.replace(cfg, tasks=tuple(new_tasks), params=params)
        return Controller.from_config(robot.pin_model, cfg)

    return make


def random_configuration(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    """Uniform within the URDF limits; the (unbounded) platform inside ±1 m, ±π."""
    model = robot.pin_model
    lower = model.lowerPositionLimit.copy()
    upper = model.upperPositionLimit.copy()
    for name, lo, hi in (("platform_x", -1, 1), ("platform_y", -1, 1), ("platform_yaw", -np.pi, np.pi)):
        i = robot.index(name)
        lower[i], upper[i] = lo, hi
    return lower + (upper - lower) * rng.random(model.nq)


def stretched_configuration(
    robot: RobotModel, arms=("left", "right"), perturbation: float = 0.0, rng: np.random.Generator | None = None
) -> np.ndarray:
    """Home pose with the given arms stretched sideways: elbow 0, hand on the shoulder line, the arm's
    pitch axes horizontal (joint 1 at π/2) so it moves in the vertical y–z plane. The exact
    singularity of the TCP translation task along world y, which no torso joint can produce."""
    q = robot.q_home.copy()
    for side in arms:
        for k in range(1, 8):
            q[robot.index(f"{side}_arm_{k}")] = np.pi / 2 if k == 1 else 0.0
    if perturbation:
        q += perturbation * (rng or np.random.default_rng(0)).standard_normal(q.shape)
    return q


@pytest.fixture(scope="session")
def random_states(robot):
    """Twelve random states and four near-singular ones (q, dq), fixed seed."""
    rng = np.random.default_rng(20261214)
    states = [(random_configuration(robot, rng), rng.normal(0, 0.5, robot.n)) for _ in range(12)]
    for arms, eps in ((("left",), 1e-4), (("right",), 1e-3), (("left", "right"), 1e-5), (("left", "right"), 0.0)):
        states.append((stretched_configuration(robot, arms, eps, rng), rng.normal(0, 0.5, robot.n)))
    return states


def minv(model: pin.Model, q: np.ndarray) -> np.ndarray:
    Mi = pin.computeMinverse(model, model.createData(), q)
    return np.triu(Mi) + np.triu(Mi, 1).T
