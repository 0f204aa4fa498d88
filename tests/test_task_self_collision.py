"""The self-collision level (``srwbc_viz/control/tasks/self_collision.py``, kind "self_collision"): its rows are
the distance's gradient, far from contact it changes nothing, it fades off like any level, and it keeps the two
hands of the default robot apart when their targets pull them together."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from srwbc_viz.control import Controller, SelfCollisionTask, TaskSpec
from srwbc_viz.errors import InvalidParameter, InvalidTask

HAND_RADIUS = 0.05  # [m] of the test geometry's hand spheres


def hand_geometry(robot, gap: float | None = None) -> pin.GeometryModel:
    """Spheres on both hands, capsules on both forearms, one on the torso; with ``gap`` the hand spheres sit
    around the midpoint of the two hands at home, ``gap`` apart (else at the wrists' origins)."""
    model = robot.pin_model
    data = model.createData()
    pin.forwardKinematics(model, data, robot.q_home)
    gm = pin.GeometryModel()
    jl, jr = model.getJointId("left_arm_7"), model.getJointId("right_arm_7")

    def add(name, joint, geometry, world_point=None):
        offset = np.zeros(3) if world_point is None else data.oMi[joint].actInv(world_point)
        frame = model.getFrameId(model.names[joint])
        return gm.addGeometryObject(pin.GeometryObject(name, joint, frame, pin.SE3(np.eye(3), offset), geometry))

    if gap is None:
        left = add("left_hand", jl, coal.Sphere(HAND_RADIUS))
        right = add("right_hand", jr, coal.Sphere(HAND_RADIUS))
    else:
        pl, pr = data.oMi[jl].translation, data.oMi[jr].translation
        mid, u = (pl + pr) / 2, (pr - pl) / np.linalg.norm(pr - pl)
        left = add("left_hand", jl, coal.Sphere(HAND_RADIUS), mid - u * (HAND_RADIUS + gap / 2))
        right = add("right_hand", jr, coal.Sphere(HAND_RADIUS), mid + u * (HAND_RADIUS + gap / 2))
    lf = add("left_forearm", model.getJointId("left_arm_5"), coal.Capsule(0.04, 0.2))
    rf = add("right_forearm", model.getJointId("right_arm_5"), coal.Capsule(0.04, 0.2))
    torso = add("torso", model.getJointId("torso_3"), coal.Capsule(0.11, 0.3))
    for a, b in ((left, right), (lf, rf), (left, rf), (lf, right), (left, torso), (right, torso)):
        gm.addCollisionPair(pin.CollisionPair(a, b))
    return gm


def collision_task(geometry=None, **kw) -> SelfCollisionTask:
    return SelfCollisionTask("self_collision", 10000.0, 600.0, 16.0, geometry, **kw)


def test_rows_are_the_distance_gradient_weighted_by_the_band_depth(robot):
    """Row k of a pair inside the band: J = −ρ ∂d/∂q / sqrt(∂d/∂q M⁻¹ ∂d/∂qᵀ), with ∂d/∂q from central differences
    of the measured distance; the coordinate is x = c X(δ); rows of pairs outside the band are 0; a lone row's
    singular value in (8) is its weight ρ."""
    model = robot.pin_model
    task = collision_task(hand_geometry(robot, gap=0.02))
    task.minv_refresh = 0.0  # c from M(q) at each q (by default M⁻¹ is reused while q moved < 0.02 rad)
    ctrl = Controller(model, [task, PostureSpec(robot)])
    rng = np.random.default_rng(3)
    checked = 0
    for trial in range(6):
        q = robot.q_home + (0 if trial == 0 else 0.01) * rng.standard_normal(robot.n)
        dyn = ctrl.dyn
        dyn.update(q, np.zeros(robot.n))
        J = np.zeros((task.dim, robot.n))
        task.jacobian(dyn, J)
        x = task.current(dyn, q)
        report = task.step_report(dyn)
        d = task.distances(q)
        inside = np.flatnonzero(d < task.distance)
        assert inside.size >= 1
        for k, p in enumerate(report.row_pair):
            if p < 0:
                assert not J[k].any() and x[k] == 0.0
                continue
            eps = 1e-6
            grad = np.array(
                [(task.distances(q + eps * e)[p] - task.distances(q - eps * e)[p]) / (2 * eps) for e in np.eye(robot.n)]
            )
            depth = task.distance - d[p]
            rho = min(depth / task.distance, 1.0)
            c = 1.0 / np.sqrt(grad @ np.linalg.solve(pin.crba(model, model.createData(), q), grad))
            np.testing.assert_allclose(J[k], -c * rho * grad, atol=1e-6 * np.abs(c * grad).max())
            assert x[k] == pytest.approx(c * depth**2 / (2 * task.distance), rel=1e-9)
            assert report.row_weight[k] == pytest.approx(rho)
            checked += 1
        assert sorted(report.row_pair[report.row_pair >= 0]) == sorted(inside)
        if inside.size == 1:
            _, diag = ctrl.step(q, np.zeros(robot.n), 0.0)
            assert diag.sigma[0] == pytest.approx(diag.reports["self_collision"].row_weight.max(), rel=1e-9)
    assert checked >= 6


def PostureSpec(robot) -> TaskSpec:
    return TaskSpec("posture", "posture", 150.0, 20.0, 10.0, impedance_only=True, options={"n_joints": robot.n})


def test_far_from_contact_the_level_changes_nothing(robot, controller_config):
    """At home and along a motion nothing is within 5 cm: τ equals that of the hierarchy without the level to
    rounding, and only the first step measured every pair."""
    task = collision_task(hand_geometry(robot))
    ctrl = Controller(robot.pin_model, [task, *controller_config.tasks], controller_config.params)
    plain = Controller(robot.pin_model, list(controller_config.tasks), controller_config.params)
    measured = []
    for k in range(200):
        t = 0.001 * k
        q = robot.q_home + 0.05 * np.sin(3 * t) * np.ones(robot.n)
        dq = 0.15 * np.cos(3 * t) * np.ones(robot.n)
        tau, diag = ctrl.step(q, dq, t)
        tau0, _ = plain.step(q, dq, t)
        assert np.abs(tau - tau0).max() <= 1e-12
        report = diag.reports["self_collision"]
        assert not report.near and (report.row_pair < 0).all() and diag.rank[0] == 0
        measured.append(report.measured)
    assert measured[0] == len(task.geometry.collisionPairs) and sum(measured[1:]) < measured[0]


def test_a_pair_inside_the_band_acts_and_fading_the_level_off_removes_it(robot, controller_config):
    """Hands 2 cm apart at home: the level has rank 1 and changes τ, pushing the hands apart; disabled (its δ ×
    the disable factor over the fade time) τ returns to that of the hierarchy without it."""
    task = collision_task(hand_geometry(robot, gap=0.02))
    params = controller_config.params
    ctrl = Controller(robot.pin_model, [task, *controller_config.tasks], params)
    plain = Controller(robot.pin_model, list(controller_config.tasks), params)
    q, dq = robot.q_home, np.zeros(robot.n)
    tau, diag = ctrl.step(q, dq, 0.0)
    tau0, _ = plain.step(q, dq, 0.0)
    assert diag.rank[0] == 1 and np.abs(tau - tau0).max() > 1.0
    report = diag.reports["self_collision"]
    assert report.near == ("left_arm_7 - right_arm_7",) and report.near_distance[0] == pytest.approx(0.02)
    # the level's torque separates the hands: the distance's rate under q̈ = M⁻¹(τ − τ₀) is positive
    grad = -ctrl.task_jacobians()[0][0]
    assert grad @ np.linalg.solve(ctrl.workspace.M, tau - tau0) > 0
    ctrl.set_enabled("self_collision", False)
    for k in range(1, int(params.fade_time / params.dt) + 20):
        tau, diag = ctrl.step(q, dq, k * params.dt)
        tau0, _ = plain.step(q, dq, k * params.dt)
    assert diag.rank[0] == 1 and np.abs(tau - tau0).max() <= 1e-9  # still measured, no longer acting


def _drag_hands_together(robot, controller_config, with_level: bool, seconds: float = 2.5) -> float:
    """Both TCP targets moved to the midpoint of the hands in 1 s (a quintic), the model's own dynamics integrated
    at 1 kHz (semi-implicit Euler). Returns the smallest distance of the hand spheres [m]."""
    geometry = hand_geometry(robot)
    ctrl = Controller(
        robot.pin_model,
        [collision_task(geometry)] * with_level + list(controller_config.tasks),
        controller_config.params,
    )
    probe = collision_task(geometry)
    Controller(robot.pin_model, [probe, PostureSpec(robot)])  # binds the probe (for its distances)
    model, data = robot.pin_model, robot.pin_model.createData()
    q, dq = robot.q_home.copy(), np.zeros(robot.n)
    pin.framesForwardKinematics(model, data, q)
    pl = data.oMf[model.getFrameId("left_tcp")].translation.copy()
    pr = data.oMf[model.getFrameId("right_tcp")].translation.copy()
    mid = (pl + pr) / 2
    dt = controller_config.params.dt
    closest = np.inf
    for k in range(int(seconds / dt)):
        s = min(k * dt, 1.0)
        s = s**3 * (10 - 15 * s + 6 * s * s)
        ctrl.set_reference("left_tcp_position", pl + s * (mid - pl))
        ctrl.set_reference("right_tcp_position", pr + s * (mid - pr))
        tau, _ = ctrl.step(q, dq, k * dt)
        dq = dq + dt * ctrl.forward_dynamics(tau)
        q = q + dt * dq
        if k % 5 == 0:
            closest = min(closest, probe.distances(q)[0])
    return closest


def test_the_hands_dragged_together_keep_2_cm_with_the_level_and_touch_without(robot, controller_config):
    on = _drag_hands_together(robot, controller_config, with_level=True)
    off = _drag_hands_together(robot, controller_config, with_level=False)
    assert on >= 0.02, f"closest {on * 1000:.1f} mm with the level"
    assert off <= 0.0, f"closest {off * 1000:.1f} mm without the level (the targets should make them touch)"


def test_options_are_checked_and_a_level_without_geometry_is_refused(robot):
    with pytest.raises(InvalidParameter, match="search_radius"):
        TaskSpec("sc", "self_collision", 1.0, 1.0, 4.0, options={"distance": 0.05, "search_radius": 0.01})
    with pytest.raises(InvalidParameter, match="max_pairs"):
        TaskSpec("sc", "self_collision", 1.0, 1.0, 4.0, options={"max_pairs": 0})
    with pytest.raises(InvalidParameter, match="not an option"):
        TaskSpec("sc", "self_collision", 1.0, 1.0, 4.0, options={"radius": 0.05})
    spec = TaskSpec("sc", "self_collision", 1.0, 1.0, 4.0, options={"max_pairs": 3})
    assert spec.dim == 3
    with pytest.raises(InvalidTask, match="collision geometry"):
        Controller(robot.pin_model, [spec, PostureSpec(robot)])
    ctrl = Controller(robot.pin_model, [spec, PostureSpec(robot)], geometry=hand_geometry(robot))
    assert ctrl.task("sc").npairs == 6


def _drag_default_robot(robot, shipped_controller_config, with_level: bool, seconds: float = 2.5):
    """As :func:`_drag_hands_together` on the default robot's own collision shapes and hierarchy (the level of
    static_config/controller.toml, or without it). Returns (closest hand pair, closest pair of all) [m]."""
    from srwbc_viz.robot.collision import pinocchio_geometry

    cfg = shipped_controller_config
    geometry = pinocchio_geometry(robot)
    specs = [t for t in cfg.tasks if with_level or not t.kind_class.needs_geometry]
    ctrl = Controller(robot.pin_model, specs, cfg.params, geometry=geometry)
    probe = SelfCollisionTask("probe", 1.0, 1.0, geometry=geometry)
    probe.bind(robot.pin_model, {})
    hands = [p for p, name in enumerate(probe.names) if "left_arm_7" in name and "right_arm_7" in name]
    model, data = robot.pin_model, robot.pin_model.createData()
    q, dq = robot.q_home.copy(), np.zeros(robot.n)
    pin.framesForwardKinematics(model, data, q)
    pl = data.oMf[model.getFrameId("left_tcp")].translation.copy()
    pr = data.oMf[model.getFrameId("right_tcp")].translation.copy()
    mid = (pl + pr) / 2
    dt = cfg.params.dt
    hand, closest = np.inf, np.inf
    for k in range(int(seconds / dt)):
        s = min(k * dt, 1.0)
        s = s**3 * (10 - 15 * s + 6 * s * s)
        ctrl.set_reference("left_tcp_position", pl + s * (mid - pl))
        ctrl.set_reference("right_tcp_position", pr + s * (mid - pr))
        tau, _ = ctrl.step(q, dq, k * dt)
        dq = dq + dt * ctrl.forward_dynamics(tau)
        q = q + dt * dq
        if k % 5 == 0:
            d = probe.distances(q)
            hand, closest = min(hand, d[hands].min()), min(closest, d.min())
    return hand, closest


def test_the_default_robots_hands_dragged_together_keep_2_cm_with_its_level_and_touch_without(
    robot, shipped_controller_config
):
    """The default robot's shapes and its controller.toml: its hands' targets at their midpoint (1 s). With the
    self-collision level the hands stay ≥ 2 cm apart and no pair touches; without it the hands touch."""
    hand_on, all_on = _drag_default_robot(robot, shipped_controller_config, with_level=True)
    hand_off, _ = _drag_default_robot(robot, shipped_controller_config, with_level=False)
    assert hand_on >= 0.02, f"hands {hand_on * 1000:.1f} mm apart at the closest, with the level"
    assert all_on > 0.0, f"a pair touched with the level ({all_on * 1000:.1f} mm)"
    assert hand_off <= 0.0, f"hands {hand_off * 1000:.1f} mm apart without the level: they should touch"


def test_a_pair_with_band_0_is_not_watched(robot):
    """pair_distance 0 (what init writes for pairs touching at home): the pair is dropped from the level."""
    gm = hand_geometry(robot, gap=0.02)
    task = collision_task(gm, pair_distance={"left_arm_7 - right_arm_7": 0.0})
    Controller(robot.pin_model, [task, PostureSpec(robot)])
    assert task.npairs == 5 and "left_arm_7 - right_arm_7" not in task.names
    assert task.distances(robot.q_home).min() > task.distance  # the close pair is gone: nothing in a band


def test_in_mujoco_the_left_hand_sent_across_the_body_keeps_the_forearm_off_the_torso(tmp_path):
    """The shipped robot and hierarchy in the simulation (MuJoCo's contacts on), the left hand's target across
    the body (where without the level the forearm comes to rest on the torso, tests/test_limits_sim.py): with
    the self-collision level no robot geom touches another and the watched pairs stay apart."""
    from srwbc_viz.config import STATIC_CONFIG
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.engine import Engine

    scenario = tmp_path / "across.toml"
    scenario.write_text(
        '[scenario]\nname = "across"\ndescription = "left hand target across the body"\nduration = 5.0\n'
        f'robot = "{STATIC_CONFIG / "robot.toml"}"\ncontroller = "{STATIC_CONFIG / "controller.toml"}"\n\n'
        '[[reference.target]]\nt = 3.0\ntask = "left_tcp_position"\nposition = [0.35, -0.2, 1.1]\n'
    )
    engine = Engine(load_scenario(scenario))
    m, d = engine.world.model, engine.world.data
    floor = {k for k in range(m.ngeom) if m.geom_bodyid[k] == 0}
    closest, active = np.inf, 0
    for k in range(5000):
        engine.step()
        robot_contacts = [c for c in d.contact[: d.ncon] if c.geom1 not in floor and c.geom2 not in floor]
        assert not robot_contacts, f"t = {k * 1e-3:.3f} s: robot geoms in contact"
        report = engine.controller.task("self_collision").step_report(engine.controller.dyn)
        if report is not None and len(report.near_distance):
            closest = min(closest, float(report.near_distance.min()))
            active = max(active, int(np.count_nonzero(report.row_weight > 0)))
    assert not engine.diverged
    assert active >= 1 and closest > 0.01, (active, closest)


_INERTIAL = (
    '<inertial><origin xyz="0.15 0 0"/><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
)
MIMIC_URDF = (
    '<robot name="mimic"><link name="base"/>'
    + "".join(f'<link name="l{k}">{_INERTIAL}</link>' for k in (1, 2, 3))
    + """
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
<limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
<limit lower="-3" upper="3" effort="10" velocity="2"/><mimic joint="j1" multiplier="-2" offset="0"/></joint>
<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
<limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
</robot>"""
)


def test_rows_are_the_distance_gradient_with_mimic_joints():
    """With a mimic joint, Pinocchio's joint Jacobians have a column per joint (nvExtended > nv): the level folds
    the mimic's column onto its master's q̇ coordinate × its multiplier. Its rows are the distance gradient over
    the model's own coordinates (central differences; the mimic follows), and fit the rows' (dim, nv) arrays
    (before, the kernel wrote nvExtended columns into them: out of bounds, a heap corruption on Talos and PR2)."""
    model = pin.buildModelFromXML(MIMIC_URDF, mimic=True)
    assert (model.nv, model.nvExtended) == (2, 3)
    gm = pin.GeometryModel()
    tip = gm.addGeometryObject(
        pin.GeometryObject(
            "tip",
            model.getJointId("j3"),
            model.getFrameId("l3"),
            pin.SE3(np.eye(3), np.array([0.2, 0, 0])),
            coal.Sphere(0.03),
        )
    )
    q0 = np.array([0.4, 0.3])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    tip_at = data.oMf[model.getFrameId("l3")].act(np.array([0.2, 0.0, 0.0]))
    side = np.cross([0.0, 0.0, 1.0], tip_at)  # the post beside the tip, where the joints move it
    near_tip = tip_at + 0.15 * side / np.linalg.norm(side)
    post = gm.addGeometryObject(pin.GeometryObject("post", 0, 0, pin.SE3(np.eye(3), near_tip), coal.Sphere(0.05)))
    gm.addCollisionPair(pin.CollisionPair(tip, post))
    task = SelfCollisionTask("self_collision", 10000.0, 600.0, 16.0, gm, distance=0.3, max_pairs=1)
    task.minv_refresh = 0.0
    posture = TaskSpec("posture", "posture", 150.0, 20.0, 10.0, impedance_only=True, options={"n_joints": 2})
    ctrl = Controller(model, [task, posture])
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(5):
        q = q0 + 0.05 * rng.standard_normal(2)
        ctrl.dyn.update(q, np.zeros(2))
        J = np.zeros((task.dim, 2))
        task.jacobian(ctrl.dyn, J)
        d = task.distances(q)
        assert d[0] < task.distance
        eps = 1e-6
        grad = np.array(
            [(task.distances(q + eps * e)[0] - task.distances(q - eps * e)[0]) / (2 * eps) for e in np.eye(2)]
        )
        assert np.abs(grad[0]) > 0.1  # the mimic chain moves the tip
        rho = min((task.distance - d[0]) / task.distance, 1.0)
        M = pin.crba(model, model.createData(), q)
        M = np.triu(M) + np.triu(M, 1).T  # (with mimic joints Pinocchio's CRBA fills the upper triangle)
        c = 1.0 / np.sqrt(grad @ np.linalg.solve(M, grad))
        np.testing.assert_allclose(J[0], -c * rho * grad, atol=1e-6 * np.abs(c * grad).max())
        checked += 1
    assert checked == 5


def test_the_mass_matrix_of_a_mimic_model_is_right_on_a_data_kept_between_calls():
    """Pinocchio 4.1's CRBA in its default (LOCAL) convention accumulates a mimic model's off-diagonal terms
    across calls on one data; ``mass_matrix`` (used by the self-collision level and the momentum observer, which
    keep their data) gives Gᵀ M_ext G at every call, G the mimic map of the same robot without the mimic tag."""
    from srwbc_viz.control.dynamics import mass_matrix
    from srwbc_viz.sim.observer import MomentumObserver

    model = pin.buildModelFromXML(MIMIC_URDF, mimic=True)
    free = pin.buildModelFromXML(MIMIC_URDF.replace('<mimic joint="j1" multiplier="-2" offset="0"/>', ""))
    G = np.array([[1.0, 0.0], [-2.0, 0.0], [0.0, 1.0]])
    data = model.createData()
    observer = MomentumObserver(model, 100.0, 0.001)
    for q in ([0.4, 0.3], [0.2, 0.5], [0.1, 0.9], [-0.7, 0.2]):
        q = np.array(q)
        Me = pin.crba(free, free.createData(), G @ q)
        expected = G.T @ (np.triu(Me) + np.triu(Me, 1).T) @ G
        np.testing.assert_allclose(mass_matrix(model, data, q), expected, atol=1e-12)
        np.testing.assert_allclose(observer._terms(q, np.zeros(2))[0], expected, atol=1e-12)
    stale = model.createData()  # (the Pinocchio behaviour this guards against: LOCAL CRBA on a kept data)
    pin.crba(model, stale, np.array([0.4, 0.3]))
    M = pin.crba(model, stale, np.array([0.1, 0.9]))
    fresh = pin.crba(model, model.createData(), np.array([0.1, 0.9]))
    assert np.abs(np.triu(M) - np.triu(fresh)).max() > 1e-3
