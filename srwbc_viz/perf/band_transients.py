r"""‖dτ/dt‖ around the joint-limit bands of a recorded run (issue 22's "no jumps"), from its ``log.npz``.

For a headless run with a joint-limit level (the shipped controller): the steps where a joint crosses the edge
of its band, the largest ‖Δτ‖/Δt [N m/s] within ±5, ±20 and ±50 ms of those crossings, the largest while a limit
row is fading (activation in (0, 1)) away from them, and the largest with no limit row active — the figures of
docs/architecture.md, "No jumps". The bands are the controller's (the level's task bound to the robot's model).

    python -m srwbc_viz.perf.band_transients RUN_DIR/log.npz [--robot robot.toml --controller controller.toml]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from srwbc_viz.analysis.metrics import load_log
from srwbc_viz.config import load_controller, load_robot
from srwbc_viz.control import Controller
from srwbc_viz.errors import SrwbcError
from srwbc_viz.robot.model import RobotModel

__all__ = ["band_transients"]

WINDOWS = (0.005, 0.02, 0.05)  # [s] either side of a band-edge crossing


def band_transients(log: dict, robot_file=None, controller_file=None) -> dict:
    """The figures of the module docstring for a loaded log (``t``, ``q``, ``tau``, ``act_1`` of the limit
    level, which must be the first level): a dict of N m/s values and the crossing times [s]."""
    robot_cfg = load_robot(robot_file) if robot_file else load_robot()
    cfg = load_controller(controller_file, robot=robot_cfg) if controller_file else load_controller(robot=robot_cfg)
    cfg = dataclasses.replace(cfg, tasks=tuple(t for t in cfg.tasks if not t.kind_class.needs_geometry))
    ctrl = Controller.from_config(RobotModel(robot_cfg).pin_model, cfg)
    jl = ctrl.task(0)
    if jl.kind != "joint_limits":
        raise SrwbcError(f"the controller's first level is {jl.kind!r}, not a joint-limit level")
    t, q, tau = np.asarray(log["t"]), np.asarray(log["q"]), np.asarray(log["tau"])
    rate = np.r_[0.0, np.linalg.norm(np.diff(tau, axis=0), axis=1) / np.diff(t)]
    inside = np.array([jl.depth(x)[0] > 0.0 for x in q])
    crossings = np.nonzero(np.any(inside[1:] != inside[:-1], axis=1))[0] + 1
    a = np.array([np.max(x) if len(x) else 0.0 for x in log["act_1"]])
    fading = (a > 0.0) & (a < 1.0)
    out: dict = {"crossings_s": [float(t[c]) for c in crossings], "max": float(rate.max())}
    out["max_at_s"] = float(t[int(np.argmax(rate))])
    out["p99"] = float(np.percentile(rate, 99))
    near = np.zeros(0, dtype=bool)
    for w in WINDOWS:
        near = np.zeros(len(t), dtype=bool)
        for c in crossings:
            near |= np.abs(t - t[c]) <= w
        out[f"edge_{w * 1e3:.0f}ms"] = float(rate[near].max()) if near.any() else 0.0
    away = fading & ~near  # (near: the widest window)
    out["fading_away_from_edges"] = float(rate[away].max()) if away.any() else 0.0
    out["no_limit_row_active"] = float(rate[a == 0.0].max()) if np.any(a == 0.0) else 0.0
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", help="a run's log.npz")
    ap.add_argument("--robot", default=None, help="robot.toml (default: the default robot's)")
    ap.add_argument("--controller", default=None, help="controller.toml (default: the shipped one)")
    args = ap.parse_args(argv)
    res = band_transients(load_log(args.log), args.robot, args.controller)
    print("band-edge crossings at", ", ".join(f"{x:.3f}" for x in res["crossings_s"]), "s")
    for w in WINDOWS:
        print(f"  max |dtau/dt| within ±{w * 1e3:.0f} ms of a crossing: {res[f'edge_{w * 1e3:.0f}ms']:.0f} N m/s")
    print(f"  while a limit row fades, farther from a crossing: {res['fading_away_from_edges']:.0f} N m/s")
    print(f"  with no limit row active: {res['no_limit_row_active']:.0f} N m/s")
    print(f"  overall: max {res['max']:.0f} N m/s at {res['max_at_s']:.3f} s, p99 {res['p99']:.0f}")


if __name__ == "__main__":
    main()
