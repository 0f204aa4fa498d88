"""Torque limits that keep priority (``control/kernel/torque_limits.py``): τ stays within the efforts, the
lowest levels are given up first, the levels above them keep their closed loop (29), and where the limits
are not reached (or are off) τ is today's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_control import _closed_loop_residuals

from srwbc_viz.control import Controller, kernel
from srwbc_viz.control.kernel.torque_limits import limit_torque
from srwbc_viz.errors import InvalidParameter
from srwbc_viz.perf.bench import moving_trajectory
from srwbc_viz.robot.self_collision import controller_geometry

ARMS_AND_TORSO = "torso_* *_arm_*"


@pytest.fixture()
def make_limited(robot, controller_config):
    """Controllers of the default hierarchy; ``effort`` and ControllerParams fields as keywords."""

    def make(effort=None, tasks: dict | None = None, **fields) -> Controller:
        specs = [dataclasses.replace(t, **(tasks or {}).get(t.name, {})) for t in controller_config.tasks]
        params = dataclasses.replace(controller_config.params, **fields)
        return Controller(robot.pin_model, specs, params, effort=effort)

    return make


def tracked_states(robot, steps: int = 600, amplitude: float = 0.25, lag: float = 0.01):
    """(t, q, q̇, q_ref, q̇_ref): a smooth whole-body motion as reference, the state a little behind it
    (as in sim1: every task tracks a compatible reference with a small error)."""
    for t, q_ref, dq_ref in moving_trajectory(robot.q_home, steps, amplitude=amplitude):
        yield t, q_ref - lag * dq_ref, dq_ref, q_ref, dq_ref


def test_limit_torque_is_the_largest_feasible_scale_lowest_first():
    """On random per-level torques: |τ| ≤ e; each sᵢ ∈ [0, 1]; a level is scaled only when every level below
    it is at 0; the scaled level's s is the largest that fits (s + 1e-9 does not); the ``kept`` top levels (1 to
    3) are never scaled, and τ is clipped (and counted) only when g + their torques alone exceed."""
    rng = np.random.default_rng(22)
    n, r = 9, 5
    seen_scaled, seen_clip = 0, 0
    for trial in range(400):
        kept = 1 + trial % 3  # the top levels never scaled (the limit levels)
        g = rng.normal(0, 20, n)
        lvl = rng.normal(0, 30, (r, n)) * rng.random((r, 1))
        effort = rng.uniform(20, 90, n)
        effort[rng.random(n) < 0.2] = np.inf
        scale, tau, report = np.ones(r), np.empty(n), np.empty(2)
        limit_torque(g, lvl, r, kept, effort, scale, tau, np.empty(n), report)
        full = g + lvl.sum(0)
        finite = effort < np.inf
        assert report[1] == pytest.approx(np.max(np.abs(full[finite]) / effort[finite]))
        assert np.all(np.abs(tau) <= effort)
        assert np.all(scale[:kept] == 1.0) and np.all((scale >= 0) & (scale <= 1))
        given_up = np.flatnonzero(scale < 1.0)
        if given_up.size:
            top = given_up[0]
            assert np.all(scale[top + 1 :] == 0.0), scale
        if report[0] > 0:
            seen_clip += 1
            assert np.all(scale[kept:] == 0.0)
            top = g + lvl[:kept].sum(0)
            assert np.any(np.abs(top)[finite] > effort[finite])
            assert np.allclose(tau, np.clip(top, -effort, effort))
            continue
        assert np.allclose(tau, g + scale @ lvl, atol=1e-9)
        if report[1] <= 1.0:
            assert np.all(scale == 1.0) and np.allclose(tau, full, rtol=0, atol=1e-12)
        elif given_up.size:
            top = given_up[0]
            seen_scaled += scale[top] > 0
            bigger = g + lvl[:top].sum(0) + min(scale[top] + 1e-9, 1.0) * lvl[top]
            assert np.any(np.abs(bigger[finite]) > effort[finite]), "s is not the largest that fits"
    assert seen_scaled > 20 and seen_clip > 20, (seen_scaled, seen_clip)


def test_limits_off_or_not_reached_leave_tau_unchanged(make_limited, robot):
    """Off, τ is today's computation (the same code path); on with the model's efforts on sim1-like tracked
    states (nothing near an effort), τ equals it to ≤ 1e-12 N m and every level is kept whole."""
    off, on = make_limited(), make_limited(torque_limits=True, torque_limited_joints=ARMS_AND_TORSO)
    assert np.all(np.isinf(on.effort_limits[:3])) and np.all(on.effort_limits[3:] == robot.pin_model.effortLimit[3:])
    worst, demand = 0.0, 0.0
    for t, q, dq, q_ref, dq_ref in tracked_states(robot):
        for c in (off, on):
            c.set_references_from_configuration(q_ref, dq_ref, np.zeros(robot.n))
        tau_off, d_off = off.step(q, dq, t)
        tau_on, d_on = on.step(q, dq, t)
        worst = max(worst, float(np.max(np.abs(tau_on - tau_off))))
        demand = max(demand, d_on.torque_demand)
        assert np.all(d_on.torque_scale == 1.0) and not d_on.torque_saturated
        assert np.all(d_off.torque_scale == 1.0) and d_off.torque_demand == 0.0
    assert 0.05 < demand < 1.0
    assert worst <= 1e-12, worst


def test_tight_efforts_hold_every_step_and_give_up_the_lowest_levels_first(make_limited, robot):
    """With efforts at 30 % of the URDF's on the arms and torso, along the bench's motion: |τₖ| ≤ effortₖ at
    every step; the platform joints are not limited; the factors are monotone (a level is scaled only
    when all below are at 0, the top one never); the diagnostics carry them per level."""
    effort = 0.3 * robot.pin_model.effortLimit
    ctrl = make_limited(effort=effort, torque_limits=True, torque_limited_joints=ARMS_AND_TORSO)
    free = make_limited()
    limited_k = np.arange(3, robot.n)
    scaled_steps = 0
    for t, q, dq in moving_trajectory(robot.q_home, 1500):
        tau, d = ctrl.step(q, dq, t)
        tau_free, _ = free.step(q, dq, t)
        assert np.all(np.abs(tau[limited_k]) <= effort[limited_k])
        s = d.torque_scale
        assert s[0] == 1.0
        below = np.flatnonzero(s < 1.0)
        if below.size:
            scaled_steps += 1
            assert np.all(s[below[0] + 1 :] == 0.0), s
            assert d.torque_demand > 1.0
            assert np.any(np.abs(tau_free[limited_k]) > effort[limited_k])
        assert [lv.torque_scale for lv in d.levels] == list(s)
    assert scaled_steps > 100


def test_levels_above_the_scaled_ones_keep_their_closed_loop_29(make_limited, random_states):
    """Strict priority under saturation: with tight efforts, every level above the highest scaled level obeys
    (29) as without limits (forward dynamics of the limited τ; μ exact, A ∈ {0, 1}); a scaled level does not
    (the test can fail)."""
    ctrl = make_limited(
        effort=np.r_[np.full(3, np.inf), np.full(17, 100.0)],
        torque_limits=True,
        transition="hard",
        mu_mode="exact",
        tasks={"posture": {"impedance_only": False, "max_reflected_inertia": 1e9}},
    )
    rng = np.random.default_rng(29)
    checked, broken, saturated = 0, 0, 0
    for q, dq in random_states:
        residuals = _closed_loop_residuals(ctrl, q, dq, rng, False)
        scale = ctrl.workspace.tau_scale.copy()
        assert np.all(np.abs(ctrl.workspace.tau[3:]) <= 100.0)
        if ctrl.workspace.tau_report[0]:  # the top level alone exceeds (random references): saturated
            saturated += 1
            continue
        scaled = np.flatnonzero(scale < 1.0)
        top = scaled[0] if scaled.size else len(scale)
        for i, (res, sc) in enumerate(residuals):
            if i < top:
                checked += 1
                assert res < 1e-6 * sc, (i, res, sc, scale)
            elif scale[i] < 0.9:
                broken += res > 1e-3 * sc
    assert checked >= 20 and broken >= 5 and saturated <= 6, (checked, broken, saturated)


def test_effort_arguments_are_checked(make_limited, robot):
    """An effort vector of the wrong length, a negative effort or an unknown joint name is refused by name;
    a mapping overrides the model's efforts joint by joint; 0 means unlimited."""
    with pytest.raises(InvalidParameter, match="20 values"):
        make_limited(effort=np.ones(3), torque_limits=True)
    with pytest.raises(InvalidParameter, match="≥ 0"):
        make_limited(effort=-np.ones(robot.n), torque_limits=True)
    with pytest.raises(InvalidParameter, match="no joint 'elbow'"):
        make_limited(effort={"elbow": 3.0}, torque_limits=True)
    c = make_limited(effort={"left_arm_2": 12.0, "torso_1": 0.0}, torque_limits=True)
    e = c.effort_limits
    assert e[robot.index("left_arm_2")] == 12.0 and np.isinf(e[robot.index("torso_1")])
    assert e[robot.index("right_arm_2")] == robot.pin_model.effortLimit[robot.index("right_arm_2")]
    c.set_torque_limits(False)
    assert c.workspace.limits_on[0] == 0 and not c.params.torque_limits
    assert "tau_lvl" in {f.name for f in kernel.LAYOUT}


def test_the_limit_levels_at_the_top_are_never_scaled(robot, controller_config, shipped_controller_config):
    """The shipped hierarchy (joint limits, self-collision, the paper's six): both limit levels are kept whole
    by the torque limits (they hold the joints off their stops and the links apart: the effort goes to them
    first); without them only the top level is."""
    cfg = shipped_controller_config
    ctrl = Controller.from_config(robot.pin_model, cfg, geometry=controller_geometry(robot, cfg.tasks))
    assert [t.kind for t in ctrl.tasks[:2]] == ["joint_limits", "self_collision"]
    assert ctrl.workspace.tau_kept[0] == 2
    assert Controller.from_config(robot.pin_model, controller_config).workspace.tau_kept[0] == 1
