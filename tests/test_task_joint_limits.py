"""The joint-limit level (``srwbc_viz/control/tasks/joint_limits.py``, kind "joint_limits", one file): its
rows are right, far from every limit it changes nothing, entering and leaving a band is as smooth as a
singular transition, and the levels below it do not disturb its active rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_control import check_closed_loop_29, check_jacobians_fd, check_strict_priority

from srwbc_viz.control import Controller, JointLimitTask, TaskSpec
from srwbc_viz.control.tasks import task_kind
from srwbc_viz.errors import InvalidParameter


def limit_spec(robot, **options) -> TaskSpec:
    joints = tuple(robot.pin_model.names[j] for j in range(4, robot.pin_model.njoints))  # not the platform
    return TaskSpec(
        "joint_limits",
        "joint_limits",
        stiffness=2000.0,
        damping=80.0,
        max_reflected_inertia=4.0,
        activation_width_ratio=0.9,
        options={"joints": joints, **options},
    )


@pytest.fixture()
def make_jl_controller(robot, controller_config):
    """The paper's hierarchy under a joint-limit level; keywords replace ControllerParams fields,
    ``tasks={name: {field: value}}`` TaskSpec fields."""

    def make(tasks: dict | None = None, **params) -> Controller:
        specs = [limit_spec(robot), *controller_config.tasks]
        specs = [dataclasses.replace(t, **(tasks or {}).get(t.name, {})) for t in specs]
        return Controller(robot.pin_model, specs, dataclasses.replace(controller_config.params, **params))

    return make


def test_the_kind_is_registered_and_its_options_are_checked(robot):
    """kind "joint_limits" is one file's class; a band ratio ≥ 0.5 or a negative band is refused by name."""
    assert task_kind("joint_limits") is JointLimitTask
    with pytest.raises(InvalidParameter, match="band_ratio"):
        limit_spec(robot, band_ratio=0.6)
    with pytest.raises(InvalidParameter, match=r"band\.left_arm_2"):
        limit_spec(robot, band={"left_arm_2": -0.1})


def test_rows_match_finite_differences(make_jl_controller, random_states, robot):
    """Jᵢ = ∂xᵢ/∂q and J̇ᵢ = d/dt Jᵢ along q̇ against central differences, for every level with the limit
    level on top (random states: many joints inside their bands)."""
    ctrl = make_jl_controller()
    inside = [int(np.count_nonzero(ctrl.task(0).row_weight(q))) for q, _ in random_states[:8]]
    assert sum(inside) >= 8, inside
    check_jacobians_fd(ctrl, random_states, robot)


def test_far_from_every_limit_the_level_changes_nothing(make_jl_controller, make_controller, robot):
    """Along a whole-body motion around home that keeps every joint out of its band, τ with the limit level
    equals τ without it to ≤ 1e-12 N m (both on the kernels' own rigid-body terms: the level's rows are a
    kernel kind, so it takes the same path; measured: equal to the bit), and to ≤ 1e-13 of |τ| against the
    hierarchy without it on Pinocchio's M, C, g; the level has rank 0."""
    from srwbc_viz.perf.bench import moving_trajectory

    with_jl, without, without_pin = make_jl_controller(), make_controller(), make_controller()
    without_pin.kernel_tree = False
    worst, worst_pin = 0.0, 0.0
    for t, q, dq in moving_trajectory(robot.q_home, 400, amplitude=0.05):
        assert not np.any(with_jl.task(0).row_weight(q, dq))
        tau_a, d = with_jl.step(q, dq, t)
        tau_b, _ = without.step(q, dq, t)
        tau_c, _ = without_pin.step(q, dq, t)
        assert d.rank[0] == 0
        worst = max(worst, float(np.max(np.abs(tau_a - tau_b))))
        worst_pin = max(worst_pin, float(np.max(np.abs(tau_a - tau_c)) / np.max(np.abs(tau_c))))
    assert worst <= 1e-12 and worst_pin <= 1e-13, (worst, worst_pin)


def test_active_rows_are_not_disturbed_by_the_levels_below(make_jl_controller, random_states, robot):
    """Strict priority: a torque J̄ᵢᵀF of any lower level does not accelerate the limit level's (nor any
    higher level's) fully active directions."""
    assert check_strict_priority(make_jl_controller, random_states, robot) > 100


def test_closed_loop_29_with_the_limit_level(make_jl_controller, random_states):
    """(29) for every level, the limit level's active rows included (τ through forward dynamics)."""
    ctrl = make_jl_controller(
        transition="hard",
        mu_mode="exact",
        tasks={"posture": {"impedance_only": False, "max_reflected_inertia": 1e9}},
    )
    check_closed_loop_29(ctrl, random_states, False)


def _sweep(ctrl: Controller, robot, joint: str):
    """Drive one joint's state through its upper band (to 80 % of it) and back (a C² cosine, 2 s) with
    every task holding its home reference; returns (max ‖Δτ‖/Δt [N m/s], the limit level's largest
    activation at each step, or 0 where the hierarchy has no limit level)."""
    jl = JointLimitTask("jl", 1.0, 1.0, joints=limit_spec(robot).options["joints"])
    jl.bind(robot.pin_model, {})
    row = list(jl.joints).index(joint)
    k = robot.index(joint)
    has_level = ctrl.kinds[0] == "joint_limits"
    q0 = robot.q_home.copy()
    ctrl.step(q0, np.zeros(robot.n), 0.0)  # every task holds home
    dt, T = 1e-3, 2.0
    lo, hi = jl.upper_edge[row] - 0.1, jl.upper_edge[row] + 0.8 * jl.band[row]
    prev, rate, acts = None, 0.0, []
    for step in range(1, int(T / dt) + 1):
        t = step * dt
        q = q0.copy()
        q[k] = lo + (hi - lo) * (0.5 - 0.5 * np.cos(2 * np.pi * t / T))
        dq = np.zeros(robot.n)
        dq[k] = (hi - lo) * np.pi / T * np.sin(2 * np.pi * t / T)
        tau, d = ctrl.step(q, dq, t)
        acts.append(d.activation[: ctrl.offsets[1]].max() if has_level else 0.0)
        if prev is not None:
            rate = max(rate, float(np.linalg.norm(tau - prev)) / dt)
        prev = tau
    return rate, np.array(acts)


def test_entering_and_leaving_a_band_is_continuous(make_jl_controller, make_controller, robot):
    """Sweeping left_arm_2 into its band and out again: the row activates (to 1) and deactivates; max ‖dτ/dt‖
    with the smooth activation stays of the order of the same sweep without the limit level, while hard
    truncation of the band (the same rows, "hard" activation) jumps."""
    smooth, acts = _sweep(make_jl_controller(), robot, "left_arm_2")
    assert acts.max() == 1.0 and acts[0] == 0.0 and acts[-1] == 0.0
    hard, _ = _sweep(make_jl_controller(transition="hard"), robot, "left_arm_2")
    base, _ = _sweep(make_controller(), robot, "left_arm_2")
    print(f"max |dtau/dt|: smooth {smooth:.0f}, hard {hard:.0f}, without the level {base:.0f} N m/s")
    assert hard > 3 * smooth
    assert smooth < 20 * base + 1e3


def _drive_toward_velocity_limit(robot, controller_config, velocity_band_ratio: float, speed: float = 3.0):
    """right_arm_1's posture reference runs at ``speed`` rad/s (its velocity limit is 1.9) for 0.8 s, the rest
    holds home; the hierarchy is the limit level (position band 10 %, the velocity band given) over the posture
    level, in closed loop with the model's own forward dynamics (1 ms, semi-implicit Euler). Returns
    (max |q̇| of the joint [rad/s], its velocity limit, the joint's position range was never entered)."""
    posture = next(t for t in controller_config.tasks if t.kind == "posture")
    spec = limit_spec(robot, band_ratio=0.1, velocity_band_ratio=velocity_band_ratio)
    ctrl = Controller(robot.pin_model, [spec, posture], controller_config.params)
    k = robot.index("right_arm_1")
    vmax = float(robot.pin_model.velocityLimit[k])
    q, dq = robot.q_home.copy(), np.zeros(robot.n)
    dt, fastest = 1e-3, 0.0
    out_of_band = True
    for step in range(800):
        t = step * dt
        q_ref = robot.q_home.copy()
        dq_ref = np.zeros(robot.n)
        q_ref[k] -= speed * t
        dq_ref[k] = -speed
        ctrl.set_reference("posture", q_ref, dq_ref)
        tau, _ = ctrl.step(q, dq, t)
        dq = dq + dt * ctrl.forward_dynamics(tau)
        q = q + dt * dq
        fastest = max(fastest, abs(dq[k]))
        out_of_band &= ctrl.task(0).row_weight(q)[ctrl.task(0).joints.index("right_arm_1")] == 0.0
    return fastest, vmax, out_of_band


def test_a_joint_driven_toward_its_velocity_limit_stays_below_it(robot, controller_config):
    """Velocity limits as a damping band on the limit level's rows: a joint whose reference runs at 1.6 × its
    velocity limit stays below the limit with the band (velocity_band_ratio 0.2: the row is active from 0.8 v̄,
    fully from 0.9 v̄), and goes past it without (ratio 0). The position band is never entered."""
    with_band, vmax, out = _drive_toward_velocity_limit(robot, controller_config, 0.2)
    without, _, _ = _drive_toward_velocity_limit(robot, controller_config, 0.0)
    print(f"max |dq| of right_arm_1: {with_band:.3f} rad/s with the band, {without:.3f} without (limit {vmax})")
    assert out
    assert without > 1.3 * vmax
    assert with_band < vmax


def test_inside_a_band_the_torque_rate_is_the_posture_giving_up_the_limit_rows_direction(
    shipped_controller_config, robot
):
    """Where ‖dτ/dt‖ peaks inside a band (issue 22's spikes, diagnosed): right_arm_4 swept into 80 % of its
    band and out (0.5 s, up to 1.6 rad/s, every task holding home, the shipped levels and torque limits). The
    peak is not at the band's edge, nor in the limit level's own torque, nor in μ: it is the posture level
    giving up the direction the limit row takes. Below the fading row Pᵢ₋₁ = I − a v vᵀ − …, so the posture's
    singular value along that direction is ≈ (1 − a) σ₀ (σ₀ ≈ 2, without the row), and it crosses the posture's
    own activation band [δ − h, δ] = [0.19, 0.32] while a goes through a slice of h/σ₀ ≈ 6 % of its fade:
    (17) of the lower level, driven through (18b) by the upper one's fade, ~16 × faster than the upper fade."""
    cfg = shipped_controller_config
    cfg = dataclasses.replace(cfg, tasks=tuple(t for t in cfg.tasks if not t.kind_class.needs_geometry))
    ctrl = Controller.from_config(robot.pin_model, cfg)
    jl = ctrl.task(0)
    row, k = list(jl.joints).index("right_arm_4"), robot.index("right_arm_4")
    post = slice(ctrl.offsets[-2], ctrl.offsets[-1])
    q0 = robot.q_home.copy()
    ctrl.step(q0, np.zeros(robot.n), 0.0)
    lo, hi = jl.upper_edge[row] - 0.1, jl.upper_edge[row] + 0.8 * jl.band[row]
    dt, T = 1e-3, 0.5
    prev, prev_lvl, rows = None, None, []
    for step in range(1, int(T / dt) + 1):
        t = step * dt
        q, dq = q0.copy(), np.zeros(robot.n)
        q[k] = lo + (hi - lo) * (0.5 - 0.5 * np.cos(2 * np.pi * t / T))
        dq[k] = (hi - lo) * np.pi / T * np.sin(2 * np.pi * t / T)
        tau, d = ctrl.step(q, dq, t)
        lvl = ctrl.workspace.tau_lvl.copy()
        if prev is not None:
            a_post = ctrl.workspace.act[post]
            rows.append(
                (
                    float(np.linalg.norm(tau - prev)) / dt,
                    float(np.linalg.norm(lvl[-1] - prev_lvl[-1])) / dt,
                    float(d.activation[: ctrl.offsets[1]].max()),
                    bool(np.any((a_post > 0.0) & (a_post < 1.0))),
                )
            )
        prev, prev_lvl = tau, lvl
    rate = np.array([r[0] for r in rows])
    i = int(np.argmax(rate))
    peak, posture_part, a_lim, posture_fading = rows[i]
    edge = max(r[0] for r in rows if r[2] < 0.05)  # at the band's edge: the row not yet (or no longer) active
    print(
        f"right_arm_4 into its band in 0.25 s: max |dtau/dt| {peak:.0f} N m/s (posture level's part {posture_part:.0f})"
        f" at a = {a_lim:.3f} of the limit row; at the band's edge {edge:.0f} N m/s"
    )
    assert posture_fading and 0.7 < a_lim < 0.99  # the posture fading its direction, late in the row's fade
    assert posture_part > 0.8 * peak  # the posture level's torque is what changes
    assert edge < 0.2 * peak  # not the band's edge
