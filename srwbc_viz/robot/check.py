r"""``srwbc-viz check SCENARIO``: what to look at before a run, found without running it.

* every mesh of the robot resolves;
* the home posture is inside the joint limits, and which joints are inside a joint-limit level's band there;
* the collision geometry: its shapes and checked pairs, no self-contact at the start posture (an error), no link
  below the floor (a warning), collision meshes that cannot be read (an error);
* each task's largest reflected mass/inertia at home (1/σ² of its smallest singular value in (8)) against its
  limit, and whether a task starts truncated there;
* joints whose damping is likely unstable at the control period, and the armature that would make it stable;
* what was locked, which mimic joints follow their masters, which links got placeholder inertias.

``srwbc-viz run`` and ``serve`` run the same checks first: an error (a mesh that does not resolve, say) ends them
with one line and exit code 2; warnings are printed and the run goes on.

Stability at the control period: :mod:`srwbc_viz.robot.stability`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from srwbc_viz.errors import ConfigError, SrwbcError
from srwbc_viz.robot.stability import STABLE_RATIO, damping_ratio, needed_armature

__all__ = ["CheckReport", "check_scenario", "run_checks"]


@dataclass
class CheckReport:
    """Lines to print, the warnings among them, and the errors that forbid a run."""

    lines: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    def text(self) -> str:
        return "\n".join(self.lines)


def check_scenario(scenario) -> CheckReport:
    """The checks of the module docstring for a loaded :class:`~srwbc_viz.scenario.Scenario`."""
    from srwbc_viz.control import Controller
    from srwbc_viz.robot.model import RobotModel, mesh_files
    from srwbc_viz.robot.self_collision import controller_geometry

    report = CheckReport()
    cfg = scenario.robot
    d = cfg.description
    say, warn = report.lines.append, report.warnings.append
    say(
        f"robot {cfg.name} ({cfg.source}): {len(d.joints)} joints, base {cfg.base}"
        + (f" ({', '.join(d.base_joints)} velocity-controlled through the admittance)" if d.base_joints else "")
    )
    if d.locked:
        more = " ..." if len(d.locked) > 8 else ""
        say(f"  locked at home: {len(d.locked)} joints ({', '.join(list(d.locked)[:8])}{more})")
    if d.mimic:
        say(
            "  mimic joints following their master: "
            + ", ".join(
                f"{j} = {m.multiplier:g}·{m.master}{f' + {m.offset:g}' if m.offset else ''}" for j, m in d.mimic.items()
            )
        )
    if d.continuous:
        say(f"  continuous joints (unbounded): {', '.join(d.continuous)}")
    if d.placeholders:
        warn(f'placeholder inertias on links {", ".join(d.placeholders)} (robot.toml: inertia = "placeholder")')
    try:
        meshes = mesh_files(cfg)
        say(f"meshes: {len(meshes)} resolved")
    except ConfigError as exc:
        report.errors.append(str(exc))
        say(f"meshes: {exc}")
    try:
        model = RobotModel(cfg)
    except ConfigError as exc:  # a collision mesh that cannot be used: said, the rest checked without collisions
        if not cfg.collision.enabled:
            raise
        report.errors.append(str(exc))
        say(f"collision: {exc}")
        cfg = dataclasses.replace(cfg, collision=dataclasses.replace(cfg.collision, enabled=False))
        model = RobotModel(cfg)
    q = scenario.trajectory(model.joint_names, model.q_home)(0.0)[0]
    _check_limits(report, cfg, model, q)
    _check_collision(report, cfg, model, q)
    ctrl = Controller.from_config(
        model.pin_model, scenario.controller, geometry=controller_geometry(model, scenario.controller.tasks)
    )
    dec = ctrl.decompose_at(q)
    _check_bands(report, ctrl, q, d.limits)
    say(f"{'task':28s} {'reflected at home':>20s} {'limit':>12s}")
    for i, task in enumerate(ctrl.tasks):
        if task.kind == "joint_limits":
            continue  # (its rows are 0 outside the bands: no reflected inertia; _check_bands says where it acts)
        sig = dec.sigma(i)[: dec.rank[i]]
        act = dec.activation(i)[: dec.rank[i]]
        unit = task.threshold_unit
        limit = ctrl.max_reflected_inertia(i)
        reflected = 1.0 / sig[-1] ** 2 if len(sig) else math.inf
        state = "ok" if np.all(act == 1.0) else ("truncated" if np.any(act == 0.0) else "fading")
        if not ctrl.enabled(i):
            state = "disabled"
        say(
            f"{task.name:28s} {reflected:14.4g} {unit:5s} {limit:8.4g} {unit:5s} {state}"
            + (f" (rank {dec.rank[i]}/{task.dim})" if dec.rank[i] < task.dim else "")
        )
        if state in ("truncated", "fading"):
            warn(
                f"task {task.name!r} starts {state} at home: it reflects {reflected:.4g} {unit} against its limit "
                f"{limit:.4g} {unit} (raise max_reflected_inertia in {scenario.controller.source.name})"
            )
    _check_collision_pairs(report, ctrl, q)
    specs = [t.spec for t in ctrl.tasks]
    ratio, _share = damping_ratio(model, specs, q, scenario.controller.params.dt)
    if ratio > STABLE_RATIO:
        need = needed_armature(model, specs, q, scenario.controller.params.dt)
        short = {j: v for j, v in need.items() if v > cfg.armature.get(j, 0.0) * (1 + 1e-9)}
        shown = ", ".join(f"{j} ≥ {v:g}" for j, v in list(short.items())[:10])
        warn(
            f"damping likely unstable at {scenario.controller.params.dt * 1e3:g} ms (dt·λ_max(M⁻¹D) = {ratio:.2f} > "
            f"{STABLE_RATIO}): raise the armature in {cfg.source.name} [robot.armature]: {shown}"
        )
    else:
        say(
            f"damping at {scenario.controller.params.dt * 1e3:g} ms: stable "
            f"(dt·λ_max(M⁻¹D) = {ratio:.2f} ≤ {STABLE_RATIO})"
        )
    for w in report.warnings:
        say(f"warning: {w}")
    return report


def _check_bands(report: CheckReport, ctrl, q: np.ndarray, urdf_ranges) -> None:
    """Each joint-limit level: the ranges robot.toml sets apart from the URDF's (``urdf_ranges``: name → (lower,
    upper)) with the bands the level builds inside them, and the joints inside their band at home (depth and band
    [rad or m]); a level whose rows act at home pushes those joints out of their bands at the start (a warning)."""
    for task in ctrl.tasks:
        if task.kind != "joint_limits":
            continue
        changed = []
        for k, j in enumerate(task.joints):
            i = ctrl.model.joints[ctrl.model.getJointId(j)].idx_q
            lo, hi = float(ctrl.model.lowerPositionLimit[i]), float(ctrl.model.upperPositionLimit[i])
            if task.finite[k] and j in urdf_ranges and (lo, hi) != tuple(urdf_ranges[j]):
                u_lo, u_hi = urdf_ranges[j]
                changed.append(
                    f"{j} {lo:.4g} … {hi:.4g} (URDF {u_lo:.4g} … {u_hi:.4g}), bands {task.band[k]:.3g} wide: free "
                    f"{task.lower_edge[k]:.4g} … {task.upper_edge[k]:.4g}"
                )
        if changed:
            report.lines.append(f"joint-limit level {task.name!r}: ranges from robot.toml: " + "; ".join(changed))
        depth, side = task.depth(q)
        inside = [k for k in range(task.dim) if depth[k] > 0.0]
        head = f"joint-limit level {task.name!r}: {int(task.finite.sum())} joints with bands"
        if not inside:
            report.lines.append(f"{head}; none inside its band at home")
            continue
        listed = "; ".join(
            f"{task.joints[k]} {depth[k]:.3g} into its {'upper' if side[k] > 0 else 'lower'} band of {task.band[k]:.3g}"
            for k in inside
        )
        report.lines.append(f"{head}; inside their band at home: {listed}")
        report.warnings.append(
            f"{len(inside)} joints start inside their limit band ({', '.join(task.joints[k] for k in inside)}): the "
            f"level {task.name!r} pushes them out at the start (move the home, or narrow band_ratio)"
        )


def _check_limits(report: CheckReport, cfg, model, q: np.ndarray) -> None:
    """What the simulation enforces (joint stops, motor force ranges) and reports (velocity limits); the start
    posture outside an enforced range is an error (MuJoCo would throw the joint back at its stop); joints without
    an effort get unlimited motors (a warning)."""
    limits = cfg.joint_limits
    torque_joints = [j for j in model.joint_names if j not in cfg.platform_joints]
    stops = [j for j in model.joint_names if limits[j].bounded]
    efforts = [j for j in torque_joints if limits[j].effort_limited]
    velocities = [j for j in model.joint_names if limits[j].velocity_limited]
    report.lines.append(
        f"joint limits: {len(stops)}/{len(model.joint_names)} position ranges enforced, {len(efforts)}/"
        f"{len(torque_joints)} motors limited to their effort, {len(velocities)} velocity limits reported"
    )
    outside = limits.outside({j: float(q[model.index(j)]) for j in model.joint_names}, margin=1e-9)
    if outside:
        report.errors.append(
            f"{cfg.source}: the start posture is outside the joint limits: "
            + "; ".join(f"{j} = {v:.4g} (range {lo:.4g} … {hi:.4g})" for j, v, lo, hi in outside)
            + " (move it inside, or widen the range in [robot.joint_limits.override])"
        )
        report.lines.append(f"home: {report.errors[-1]}")
    else:
        report.lines.append("home: inside the joint limits")
    g = pin.computeGeneralizedGravity(model.pin_model, model.pin_model.createData(), q)
    weak = [(j, abs(g[model.index(j)]), limits[j].effort) for j in efforts if abs(g[model.index(j)]) > limits[j].effort]
    if weak:
        report.warnings.append(
            "motors too weak to hold the robot at home (gravity > effort): "
            + "; ".join(f"{j} needs {load:.3g}, effort {e:g}" for j, load, e in weak)
            + f" (set effort = false for them in {cfg.source.name} [robot.joint_limits.override]; init does)"
        )
    missing = [j for j in torque_joints if limits[j].effort_on and limits[j].effort <= 0.0]
    if missing:
        more = " ..." if len(missing) > 8 else ""
        report.warnings.append(
            f"no effort in the URDF for {len(missing)} joints ({', '.join(missing[:8])}{more}): their motors are "
            f"unlimited (set one in {cfg.source.name} [robot.joint_limits.override], or effort = false to say so)"
        )


def _check_collision(report: CheckReport, cfg, model, q: np.ndarray) -> None:
    """The collision geometry's size; a self-contact at the start posture is an error (MuJoCo would push the links
    apart at once), a link below the floor a warning."""
    from srwbc_viz.robot.collision import collision_pairs, collision_shapes
    from srwbc_viz.robot.init_collision import home_contacts

    if not cfg.collision.enabled:
        report.lines.append("collision: off ([robot.collision] enabled = false)")
        return
    shapes = collision_shapes(model)
    meshes = sum(s.kind == "mesh" for s in shapes)
    report.lines.append(
        f"collision: {len(shapes)} shapes ({meshes} mesh hulls) on {len({s.link for s in shapes})} links, "
        f"{len(collision_pairs(model))} link pairs checked"
    )
    touching = home_contacts(model, q, clearance=0.0)
    selfs = [(a, b, d) for a, b, d in touching if a != "floor"]
    floors = [(b, d) for a, b, d in touching if a == "floor"]
    if selfs:
        report.errors.append(
            f"{cfg.source}: self-contact at the start posture: "
            + "; ".join(f"{a}–{b} ({-d * 1e3:.1f} mm deep)" for a, b, d in selfs)
            + " (move the home, or exclude the pair in [robot.collision] exclude)"
        )
        report.lines.append(f"self-contact: {report.errors[-1]}")
    else:
        report.lines.append("self-contact at the start posture: none")
    if floors:
        report.warnings.append(
            "links below the floor at the start posture: "
            + "; ".join(f"{link} ({-d * 1e3:.1f} mm)" for link, d in floors)
            + " (lift the base: base_pose in [robot])"
        )


def run_checks(scenario, stream) -> None:
    """The checks before ``run`` and ``serve``: warnings to ``stream``; an error raises SrwbcError (one line)."""
    report = check_scenario(scenario)
    for w in report.warnings:
        stream.write(f"srwbc-viz: warning: {w}\n")
    if report.errors:
        raise SrwbcError(report.errors[0])


def _check_collision_pairs(report, ctrl, q) -> None:
    """The self-collision levels' pairs at home: those inside their band (a warning: the level acts from the
    start) and those within the search radius."""
    for task in ctrl.tasks:
        if not task.needs_geometry:
            continue
        d = task.distances(q)
        inside = [(task.names[p], d[p], task.band[p]) for p in np.argsort(d) if d[p] < task.band[p]]
        near = [(task.names[p], d[p]) for p in np.argsort(d) if task.band[p] <= d[p] < task.radius[p]]
        report.lines.append(
            f"{task.name}: {task.npairs} collision pairs; at home {len(inside)} inside their band, "
            f"{len(near)} more within the search radius ({task.search_radius * 1000:g} mm)"
        )
        for name, dist, band in inside:
            report.warnings.append(
                f"pair {name} is {dist * 1000:.1f} mm apart at home, inside its {band * 1000:g} mm band: the "
                f"{task.name!r} level acts from the start (pair_distance in the controller file narrows it)"
            )
        for name, dist in near:
            report.lines.append(f"  {name}: {dist * 1000:.1f} mm")
        closest = ", ".join(
            f"{task.names[p]} {d[p] * 1000:.1f} mm (band {task.band[p] * 1000:g})" for p in np.argsort(d)[:3]
        )
        report.lines.append(f"  closest at home: {closest}")
