r"""``srwbc-viz init ROBOT.urdf --out DIR``: the files that make any URDF robot run as it is.

It writes ``DIR/robot.toml``, ``DIR/controller.toml`` and ``DIR/free.toml`` (a free-play scenario):

* **home**: an SRDF ``group_state`` next to the URDF (home, default, half_sitting, neutral, ...) if there is
  one, else all joints at 0, kept 0.05 rad (or 5 % of the range) inside their limits; when an end-effector
  is near a singularity there, the best-conditioned of a fixed set of nearby postures inside the limits;
* **base**: ``fixed`` (the root welded to the world, lifted so that the robot stands on the floor) or
  ``planar`` (virtual platform x, y, yaw joints with the admittance interface; wheels and casters locked);
* **end-effectors**: ``--tcp FRAME`` (repeatable), else per kinematic chain the link best named as one
  (tcp > tool/end_effector/ee > grasp > gripper/hand/palm/flange > wrist), fingers beyond it excluded;
* **hierarchy**: the platform pose first (planar base), then per end-effector a translation and a rotation
  task, a posture task over all joints last (impedance-only, Remark 2) — as in the paper's Section V;
* **thresholds**: from each level's largest reflected mass/inertia at home, with room (so that no task
  starts truncated), never below the paper's 25 kg and 1 kg m²;
* **gains**: translations 1000 N/m, rotations 100 N m/rad, posture 100 N m/rad (200 N/m, 50 N m/rad on a
  planar base), each damped critically for its inertia at home;
* **armature**: per joint, the least rotor inertia that keeps the damping stable at 1 ms
  (:func:`srwbc_viz.robot.stability.needed_armature`);
* **collision**: ``[robot.collision]`` with the excluded link pairs (adjacent, the SRDF's, always or never in
  contact over random configurations), and a home moved out of self-contact
  (:mod:`srwbc_viz.robot.init_collision`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from srwbc_viz.control.dynamics import link_frame
from srwbc_viz.control.transitions import DEFAULT_TRANSITION
from srwbc_viz.errors import ConfigError
from srwbc_viz.robot.end_effectors import _short, find_end_effectors
from srwbc_viz.robot.init_collision import FLOOR_GAP, clear_home, collision_lines, exclusions, lowest_point, overlapping
from srwbc_viz.robot.init_limits import limit_lines, weak_motors
from srwbc_viz.robot.init_toml import _key, _toml

__all__ = ["InitResult", "find_end_effectors", "init_robot"]

#: SRDF group states taken as home, in this order.
HOME_STATES = ("home", "default", "half_sitting", "neutral", "ready", "standing", "arm_up", "init")
#: Joints a planar base makes redundant (the virtual platform joints move it).
WHEELS = ("*wheel*", "*caster*")
TRANSLATION_STIFFNESS = 1000.0  # [N/m]
ROTATION_STIFFNESS = 100.0  # [N m/rad]
POSTURE_STIFFNESS = 100.0  # [N m/rad or N/m]
PLATFORM_STIFFNESS = (400.0, 400.0, 100.0)  # [N/m, N/m, N m/rad] (the paper's Table I)
LIMIT_BAND_RATIO = 0.05  # the joint-limit level's band: this share of each joint's range
LIMIT_VELOCITY_BAND_RATIO = 0.0  # its velocity damping band (off: see docs/architecture.md, "Velocity limits")
HOME_BAND_MARGIN = 2.0  # a home is kept this many bands from each limit (so a push at home stays out of the band)
LIMIT_STIFFNESS, LIMIT_DAMPING = 2000.0, 80.0  # its impedance (rows scaled to σ ≈ the row weight)
MIN_LIMIT = {"translation": 25.0, "rotation": 1.0, "platform_pose": 25.0, "posture": 10.0}  # the paper's
THRESHOLD_MARGIN = 2.0  # limit = margin × reflected inertia at home (rounded up)
HOME_MARGIN = 0.05  # [rad or m] a home is kept this far inside each joint's range (at most ...
HOME_MARGIN_SHARE = 0.05  # ... this share of the range)
SINGULAR_CONDITION = 0.05  # an end-effector's σ_min/σ_max below this at home: look for a better home


@dataclass(frozen=True)
class InitResult:
    """What ``init`` wrote and found."""

    robot: Path
    controller: Path
    scenario: Path
    end_effectors: tuple[str, ...]
    locked: tuple[str, ...]
    home_from: str


DEFAULT_WIDTH_RATIO = 0.4  # h/δ of every level but those that set their own (the paper's)


def _nice_ceil(x: float) -> float:
    """x rounded up to two significant digits."""
    if x <= 0 or not math.isfinite(x):
        return x
    e = 10 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(x / e - 1e-9) * e


def _srdf_home(urdf: Path, joints) -> tuple[dict[str, float], str] | None:
    """Joint values of the first HOME_STATES group state of an SRDF next to the URDF."""
    candidates = [
        urdf.with_suffix(".srdf"),
        *sorted(urdf.parent.parent.glob("srdf/*.srdf")),
        *sorted(urdf.parent.glob("*.srdf")),
    ]
    stem = urdf.stem
    candidates.sort(key=lambda p: (p.stem != stem, not p.stem.startswith(stem.split("_")[0]), str(p)))
    for path in candidates:
        if not path.is_file():
            continue
        try:
            states = {s.get("name"): s for s in ET.parse(path).getroot().iter("group_state")}
        except ET.ParseError:
            continue
        for name in HOME_STATES:
            if name in states:
                values = {}
                for j in states[name].iter("joint"):
                    try:
                        values[j.get("name")] = float(j.get("value").split()[0])
                    except (AttributeError, ValueError, IndexError):
                        continue
                values = {k: v for k, v in values.items() if k in joints}
                if values:
                    return values, f"{path.name}: {name}"
    return None


def init_robot(
    urdf: str | Path,
    out: str | Path,
    *,
    base: str = "fixed",
    tcp: tuple[str, ...] = (),
    lock: tuple[str, ...] = (),
    mimic: str = "follow",
    name: str | None = None,
    inertia: str = "error",
) -> InitResult:
    """Write robot.toml, controller.toml and free.toml for ``urdf`` into ``out`` (module docstring)."""
    from srwbc_viz.config import load_controller, load_robot
    from srwbc_viz.control import TaskSpec
    from srwbc_viz.robot.model import RobotModel, mesh_files
    from srwbc_viz.robot.self_collision import insert_level, self_collision_spec
    from srwbc_viz.robot.stability import needed_armature
    from srwbc_viz.robot.urdf import read_description

    urdf = Path(urdf).resolve()
    out = Path(out)
    if base not in ("fixed", "planar"):
        raise ConfigError("--base", "(command line)", f"{base!r} is not one of 'fixed', 'planar'")
    name = name or urdf.stem
    lock = tuple(lock) + (WHEELS if base == "planar" else ())
    raw = read_description(urdf, base="urdf", inertia=inertia)  # names and limits as the file has them
    lock = tuple(p for p in dict.fromkeys(lock) if any(_match(j, p) for j in raw.joints) or p not in WHEELS)
    lock += tuple(j for j in _massless_joints(raw) if not any(_match(j, p) for p in lock))
    srdf = _srdf_home(urdf, raw.joints)
    home, home_from = (dict(srdf[0]), srdf[1]) if srdf else ({}, "zeros")
    for j, (lo, hi) in raw.limits.items():
        m = _home_margin(lo, hi)
        home[j] = float(min(max(home.get(j, 0.0), lo + m), hi - m))
    out.mkdir(parents=True, exist_ok=True)
    robot_path, controller_path, scenario_path = out / "robot.toml", out / "controller.toml", out / "free.toml"

    def _inside(joint: str, value: float) -> bool:
        lo, hi = raw.limits.get(joint, (-math.inf, math.inf))
        return lo <= value <= hi

    def write_robot(
        home_values: dict[str, float],
        armature: dict[str, float],
        pose: list[float],
        weak: dict[str, float] | None = None,
        collision: list[str] | None = None,
    ) -> None:
        lines = [
            f"# {name}: written by `srwbc-viz init {urdf.name}`. Edit freely; `srwbc-viz check {out}/free.toml`",
            "# says what to look at (reflected masses at home, stability at 1 ms, meshes).",
            "",
            "[robot]",
            f"name = {_toml(name)}",
            f"urdf = {_toml(str(urdf))}",
            f"base = {_toml(base)}",
            f"base_pose = {_toml(pose)}   # x, y, z [m], roll, pitch, yaw [rad]",
        ]
        if lock:
            lines.append(f"lock = {_toml(list(lock))}   # frozen at home, out of the controller and the simulation")
        lines += [
            f"mimic = {_toml(mimic)}   # mimic joints: follow their master (equality constraint) or lock",
            f"inertia = {_toml(inertia)}",
            'controller = "controller.toml"   # the default hierarchy (serve --robot)',
            "",
            "# Rotor inertia [kg m² or kg]: the least that keeps the damping stable at 1 ms",
            "[robot.armature]",
        ]
        lines += [f"{_key(j)} = {_toml(v)}" for j, v in armature.items()]
        lines += ["", f"# Home posture [rad or m] (from {home_from})", "[robot.home]"]
        lines += [f"{_key(j)} = {_toml(round(v, 6) if _inside(j, round(v, 6)) else v)}" for j, v in home_values.items()]
        lines += ["", *limit_lines(raw, home_values, weak or {})]
        lines += ["", *collision] if collision else []
        robot_path.write_text("\n".join(lines) + "\n")

    # a first robot.toml (no armature, standing on the floor) to build the model from
    write_robot(home, {}, [0.0] * 6)
    config = load_robot(robot_path)
    mesh_files(config)  # every mesh resolves (else one line naming it)
    model = RobotModel(config)
    pose = [0.0, 0.0, _floor_offset(model), 0.0, 0.0, 0.0]
    found, share = exclusions(RobotModel(load_robot(robot_path)))
    write_robot(home, {}, pose, collision=collision_lines(found))
    config = load_robot(robot_path)
    model = RobotModel(config)
    exclude = config.description.base_joints
    ees = list(tcp) if tcp else find_end_effectors(model.pin_model, config.description.links, exclude)
    for frame in ees:
        if frame not in config.description.links:
            raise ConfigError(
                "--tcp",
                "(command line)",
                f"{frame!r} is not a link of {urdf.name}; links: " + ", ".join(config.description.links),
            )
    if not ees:
        raise ConfigError(urdf, "(end-effectors)", "found no end-effector link; name one with --tcp FRAME")
    q_home = model.q_home
    q_home, moved = _conditioned_home(model, ees, q_home, exclude)
    if moved:
        home_from += ", moved away from a singular posture"
    margin = np.array([_home_margin(a, b) for a, b in zip(*_limits(model), strict=True)])
    found["default"] = overlapping(model, q_home, margin, share)
    if found["default"]:  # (shapes that overlap wherever the joints are: excluded, the model reloaded)
        write_robot(home, {}, pose, collision=collision_lines(found))
        config = load_robot(robot_path)
        model = RobotModel(config)
    q_home, contacts, left = clear_home(model, q_home, margin)
    if contacts:
        pairs = ", ".join(f"{a}–{b}" for a, b, _ in contacts)
        home_from += f", still in contact ({pairs}): see check" if left else f", moved out of contact ({pairs})"
    home = {j: float(q_home[model.index(j)]) for j in model.joint_names}

    def specs(limits: dict[str, float] | None = None, gains: dict | None = None) -> list[TaskSpec]:
        out_specs = []
        big = 1e9
        if base == "planar":
            out_specs.append(
                TaskSpec(
                    "platform",
                    "platform_pose",
                    list(PLATFORM_STIFFNESS),
                    [100.0, 100.0, 40.0],
                    (limits or {}).get("platform", big),
                    options={"frame": config.description.base_link},
                )
            )
        for ee in ees:
            short = _short(ee)
            for kind, k, suffix in (
                ("translation", TRANSLATION_STIFFNESS, "position"),
                ("rotation", ROTATION_STIFFNESS, "orientation"),
            ):
                task = f"{short}_{suffix}"
                damping = (gains or {}).get(task, 2.0 * math.sqrt(k))
                out_specs.append(TaskSpec(task, kind, k, damping, (limits or {}).get(task, big), options={"frame": ee}))
        posture_k, posture_d = (gains or {}).get("posture", ([POSTURE_STIFFNESS] * model.n, [10.0] * model.n))
        out_specs.append(
            TaskSpec(
                "posture",
                "posture",
                list(posture_k),
                list(posture_d),
                (limits or {}).get("posture", big),
                impedance_only=True,
                options={"joints": model.joint_names},
            )
        )
        return out_specs

    # gains: critical damping for the inertia each level reflects at home (without armature); the armature that
    # keeps that damping stable at 1 ms; then the limits from the inertia reflected with it
    gains = _gains(model, specs(), q_home, exclude)
    armature = needed_armature(model, specs(gains=gains), q_home)
    for j, value in armature.items():
        model.pin_model.armature[model.index(j)] = value
    reflected = _reflected(model, specs(gains=gains), q_home)
    limits = {}
    for name_, kind in ((t.name, t.kind) for t in specs()):
        r = reflected[name_]
        floor = MIN_LIMIT[kind]
        limits[name_] = max(floor, _nice_ceil(THRESHOLD_MARGIN * r)) if math.isfinite(r) else floor
    final = [limit_level(model.joint_names), *specs(limits, gains)]
    # the self-collision level (issue 22), right below the joint-limit level: pairs from the robot's geometry
    final = insert_level(final, self_collision_spec(model, q_home))
    collision = collision_lines(found)
    write_robot(home, {j: armature[j] for j in model.joint_names}, pose, weak_motors(model, q_home), collision)
    torque_joints = [j for j in model.joint_names if j not in exclude]  # (a planar base is velocity-controlled)
    _write_controller(controller_path, final, name, reflected, torque_joints if exclude else None)
    scenario_path.write_text(
        f"# Free play with {name}: the robot holds its home pose. Push it, move its targets, switch tasks off and on.\n"
        f'[scenario]\nname = "free"\ndescription = "{name}: hold the home pose."\nduration = 10.0\n'
        f'robot = "robot.toml"\ncontroller = "controller.toml"\n'
    )
    load_controller(controller_path, load_robot(robot_path))  # what was written loads
    return InitResult(
        robot_path, controller_path, scenario_path, tuple(ees), tuple(config.description.locked), home_from
    )


def _reflected(model, specs, q: np.ndarray) -> dict[str, float]:
    """Each level's largest reflected mass/inertia at q (1/σ² of its smallest nonzero singular value in (8),
    all directions kept); NaN for a level with no direction left."""
    from srwbc_viz.control import Controller, ControllerParams

    ctrl = Controller(model.pin_model, specs, ControllerParams())
    d = ctrl.decompose_at(q)
    out = {}
    for i, task in enumerate(ctrl.tasks):
        sig = d.sigma(i)[: d.rank[i]]
        out[task.name] = float(1.0 / sig[-1] ** 2) if len(sig) else math.nan
    return out


def _gains(model, specs, q: np.ndarray, base_joints) -> dict:
    """Damping for critical damping at home: translations and rotations 2√(K λ) with λ the geometric mean of
    the level's reflected inertias; posture joints 2·0.7·√(K Mⱼⱼ)."""
    from srwbc_viz.control import Controller, ControllerParams

    ctrl = Controller(model.pin_model, specs, ControllerParams())
    d = ctrl.decompose_at(q)
    gains: dict = {}
    for i, task in enumerate(ctrl.tasks):
        if task.kind not in ("translation", "rotation"):
            continue
        sig = d.sigma(i)[: d.rank[i]]
        lam = float(1.0 / (sig[0] * sig[-1])) if len(sig) else 1.0
        k = task.spec.diagonal("stiffness")[0]
        gains[task.name] = _nice_ceil(2.0 * math.sqrt(k * lam))
    M = pin.crba(model.pin_model, model.pin_model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    stiff = np.full(model.n, POSTURE_STIFFNESS)
    for j in base_joints:  # the planar base's joints, as the default robot's posture level has them
        stiff[model.index(j)] = {"platform_x": 200.0, "platform_y": 200.0, "platform_yaw": 50.0}[j]
    damp = [_nice_ceil(2.0 * 0.7 * math.sqrt(stiff[k] * M[k, k])) for k in range(model.n)]
    gains["posture"] = (stiff.tolist(), damp)
    return gains


def _massless_joints(description) -> list[str]:
    """Movable joints that move no mass (no <inertial> below them): they have no dynamics; init locks them."""
    root = ET.fromstring(description.xml)
    mass = {}
    for link in root.findall("link"):
        m = link.find("inertial/mass")
        mass[link.get("name")] = float(m.get("value", "0")) if m is not None else 0.0
    children: dict[str, list[str]] = {}
    child_of = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
        child_of[j.get("name")] = j.find("child").get("link")

    def subtree(link: str) -> float:
        return mass.get(link, 0.0) + sum(subtree(c) for c in children.get(link, []))

    return [j for j in description.joints if subtree(child_of[j]) <= 0.0]


def _match(joint: str, pattern: str) -> bool:
    import fnmatch

    return fnmatch.fnmatchcase(joint, pattern)


def _floor_offset(model) -> float:
    """How far to lift the root so that the lowest point of the robot's visuals and collision shapes at home is
    FLOOR_GAP above the floor (0 if nothing is lower) [m]."""
    lowest = min(float(model.bounding_box()[0][2]), lowest_point(model, model.q_home))
    return round(-lowest + FLOOR_GAP, 4) if math.isfinite(lowest) and lowest < FLOOR_GAP else 0.0


def _limits(model) -> tuple[np.ndarray, np.ndarray]:
    return model.pin_model.lowerPositionLimit.copy(), model.pin_model.upperPositionLimit.copy()


def _home_margin(lower: float, upper: float) -> float:
    """How far inside its range a joint's home is kept [rad or m]: the simulation's joint stops would hold a
    joint at home against its stop (PR2's shoulder pan, torso lift and wrist flex sat on theirs), and the
    controller's limit band starts before it."""
    span = upper - lower
    if not span > 0:
        return 0.0
    # and a band clear of the joint-limit level's band (a home inside it would be pushed out at the start, and one
    # at its edge enters it at the first push: PR2's left elbow and wrist held a 20 N push to 1.5 mm)
    band = LIMIT_BAND_RATIO * span if math.isfinite(span) else 0.0
    return max(min(HOME_MARGIN, HOME_MARGIN_SHARE * span), HOME_BAND_MARGIN * band)


def _conditioned_home(model, ees: list[str], q0: np.ndarray, exclude) -> tuple[np.ndarray, bool]:
    """q0, or — when an end-effector's weighted Jacobian is near singular there — the best-conditioned of
    a fixed set of nearby postures inside the limits."""
    pm = model.pin_model
    data = pm.createData()
    lower, upper = pm.lowerPositionLimit.copy(), pm.upperPositionLimit.copy()
    fixed = [model.index(j) for j in exclude]

    def condition(q: np.ndarray) -> float:
        pin.computeJointJacobians(pm, data, q)
        pin.updateFramePlacements(pm, data)
        worst = math.inf
        for ee in ees:
            J = pin.getFrameJacobian(pm, data, link_frame(pm, ee), pin.LOCAL_WORLD_ALIGNED)
            J[:, fixed] = 0.0
            for rows in (slice(0, 3), slice(3, 6)):
                s = np.linalg.svd(J[rows], compute_uv=False)
                worst = min(worst, s[-1] / s[0] if s[0] > 0 else 0.0)
        return worst

    best, best_c = q0, condition(q0)
    if best_c >= SINGULAR_CONDITION:
        return q0, False
    rng = np.random.default_rng(0)
    margin = np.array([_home_margin(a, b) for a, b in zip(lower, upper, strict=True)])
    lo = np.maximum(lower + margin, q0 - 0.8)
    hi = np.minimum(upper - margin, q0 + 0.8)
    for _ in range(300):
        q = q0 + (rng.random(len(q0)) * 2 - 1) * 0.8
        q = np.clip(q, lo, hi)
        q[fixed] = q0[fixed]
        c = condition(q)
        if c > best_c:
            best, best_c = q, c
    return best, best is not q0


def limit_level(joints):
    """The joint-limit level init puts at the top of every hierarchy: a band of LIMIT_BAND_RATIO of each
    joint's range, a velocity damping band of LIMIT_VELOCITY_BAND_RATIO of each velocity limit."""
    from srwbc_viz.control import TaskSpec

    return TaskSpec(
        "joint_limits",
        "joint_limits",
        LIMIT_STIFFNESS,
        LIMIT_DAMPING,
        4.0,
        activation_width_ratio=0.9,
        options={
            "joints": tuple(joints),
            "band_ratio": LIMIT_BAND_RATIO,
            "velocity_band_ratio": LIMIT_VELOCITY_BAND_RATIO,
        },
    )


def _write_controller(
    path: Path, specs, name: str, reflected: dict[str, float], torque_joints: list[str] | None = None
) -> None:
    lines = [
        f"# {name}: the hierarchy `srwbc-viz init` chose, highest priority first (docs/architecture.md,",
        "# docs/own-robot.md). max_reflected_inertia: each level's largest reflected mass [kg] or inertia",
        "# [kg m²] at home is given in the comment; the limit leaves room so that no task starts truncated.",
        "",
        "[controller]",
        "dt = 0.001",
        f'transition = "{DEFAULT_TRANSITION}"',
        f"activation_width_ratio = {DEFAULT_WIDTH_RATIO}",
        "disable_factor = 50.0",
        "fade_time = 1.0",
        "null_space_compliance = false",
        'mu_mode = "numeric"',
        "mu_rate_limit = 20.0",
        "torque_limits = true   # |tau| within each joint's effort, the lowest levels given up first",
        f"torque_limited_joints = {_toml(' '.join(torque_joints) if torque_joints else '*')}",
    ]
    for spec in specs:
        lines += ["", "[[task]]", f"name = {_toml(spec.name)}", f"kind = {_toml(spec.kind)}"]
        for key, value in spec.options.items():
            if key == "joints":
                continue  # all joints, in order: the default
            lines.append(f"{key} = {_toml(value)}")
        for key in ("stiffness", "damping"):
            values = list(getattr(spec, key))
            if spec.kind == "posture":
                joints = spec.options["joints"]
                default = max(set(values), key=values.count)
                table = {"default": default, **{j: v for j, v in zip(joints, values, strict=True) if v != default}}
                lines.append(f"{key} = {_toml(table)}")
            else:
                lines.append(f"{key} = {_toml(values[0] if len(set(values)) == 1 else values)}")
        if spec.kind == "joint_limits":
            lines.append(f"max_reflected_inertia = {_toml(spec.max_reflected_inertia)}   # delta = 0.5 of the band")
            lines.append(f"activation_width_ratio = {_toml(spec.activation_width_ratio)}")
            continue
        r = reflected.get(spec.name, math.nan)
        at_home = f"   # at home: {r:.3g}" if math.isfinite(r) else ""
        lines.append(f"max_reflected_inertia = {_toml(spec.max_reflected_inertia)}{at_home}")
        if spec.activation_width_ratio != DEFAULT_WIDTH_RATIO:  # (a limit level's own h/δ)
            lines.append(f"activation_width_ratio = {_toml(spec.activation_width_ratio)}")
        if spec.impedance_only:
            lines.append("impedance_only = true")
    path.write_text("\n".join(lines) + "\n")
