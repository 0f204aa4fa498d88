"""``srwbc_viz.perf.band_transients``: ‖dτ/dt‖ around the joint-limit bands of a recorded run, on a synthetic log
whose one joint crosses its band's edge and whose τ jumps at a known step."""

from __future__ import annotations

import dataclasses

import numpy as np

from srwbc_viz.config import load_controller
from srwbc_viz.control import Controller
from srwbc_viz.perf.band_transients import band_transients


def test_the_figures_locate_a_jump_inside_a_band_away_from_its_edge(robot, robot_config):
    cfg = load_controller(robot=robot_config)
    cfg = dataclasses.replace(cfg, tasks=tuple(t for t in cfg.tasks if not t.kind_class.needs_geometry))
    jl = Controller.from_config(robot.pin_model, cfg).task(0)
    row = list(jl.joints).index("left_arm_2")
    k = robot.index("left_arm_2")
    steps, dt = 400, 1e-3
    t = np.arange(steps) * dt
    q = np.tile(robot.q_home, (steps, 1))
    q[:, k] = jl.upper_edge[row] - 0.05 + 0.1 * t / t[-1]  # crosses the edge half-way, at t ≈ 0.2 s
    tau = np.zeros((steps, robot.n))
    tau[300:, 0] = 5.0  # a 5 N m jump 0.1 s after the crossing: 5000 N m/s
    act = [np.array([0.5 if q[s, k] > jl.upper_edge[row] else 0.0]) for s in range(steps)]
    res = band_transients({"t": t, "q": q, "tau": tau, "act_1": act})
    assert len(res["crossings_s"]) == 1 and abs(res["crossings_s"][0] - 0.2) < 2e-3
    assert res["edge_5ms"] == 0.0 and res["edge_50ms"] == 0.0
    assert np.isclose(res["fading_away_from_edges"], 5000.0) and np.isclose(res["max_at_s"], t[300])
    assert res["no_limit_row_active"] == 0.0
