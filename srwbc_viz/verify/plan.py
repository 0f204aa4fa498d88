r"""The experiments of ``verify`` for one robot, from its hierarchy and geometry (:mod:`.geometry`) and the
settings (:mod:`.settings`): each one a scenario file written into ``OUT/scenarios/`` (so that ``srwbc-viz run``
reruns it as it is) and what its claims need to know; what cannot be built is skipped, with the reason.

* **stretch** (Simulation #1's claims), per end-effector and transition mode: as in sim1, the arm's joint
  reference passes through the straightened arm q* at the boundary of the frame's workspace along u
  (:mod:`.geometry`): it starts at home + ``stretch_from`` (q* − home), goes to home + ``stretch_fraction``
  (q* − home) (within the joints' ranges) and back, twice, each leg at ``stretch_speed`` (sim1's arms cross their
  stretched configuration at about 0.7 rad/s): four crossings of the singularity. Every task's reference is the
  forward kinematics of it (the other end-effectors and the torso hold home). An end-effector whose straightened
  arm does not exceed its level's reflected-mass limit is skipped: "stretch unreachable";
* **impedance** (Simulation #2's), on the first end-effector with null-space compliance (30) on: a force F = K d
  (push), then its orientation level disabled and a torque on its frame (twist), removed, and time to settle;
* **contact**: a table under the first end-effector (lowered until it stands clear of the robot at home), its
  target pressed ``table_depth`` below the top.

On the paper's own robot (its ``static_config/robot.toml``) at full duration, the shipped ``sim1`` (three modes)
and ``sim2`` run too ("paper"): docs/paper.md's Section V numbers, reproduced (:func:`.claims.paper_claims`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from srwbc_viz.config import STATIC_CONFIG
from srwbc_viz.errors import ConfigError, SrwbcError
from srwbc_viz.robot.init_toml import _key, _toml
from srwbc_viz.verify.geometry import EndEffector, RobotFacts
from srwbc_viz.verify.settings import VerifySettings

__all__ = ["MODES", "Experiment", "Skip", "build_experiments", "write_base"]

MODES = ("smooth", "hard", "dls")
TRANSIENT = 0.5  # [s] held at home first (the analysis' transient, :data:`srwbc_viz.analysis.metrics.TRANSIENT`)


@dataclass(frozen=True)
class Experiment:
    """One run to make per sensing: its scenario file and what the claims read (``info``: times, sizes)."""

    name: str
    kind: str  # stretch | impedance | contact | paper_sim1 | paper_sim2
    scenario: Path
    task: str | None = None
    transition: str | None = None
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Skip:
    """What verify did not build or judge, and why (one line)."""

    what: str
    reason: str


def _header(name: str, description: str, duration: float, robot: Path, controller: Path) -> list[str]:
    return [
        "# Written by `srwbc-viz verify`: rerun with `srwbc-viz run THIS_FILE --out DIR`.",
        "[scenario]",
        f"name = {_toml(name)}",
        f"description = {_toml(description)}",
        f"duration = {_toml(round(duration, 6))}",
        f"robot = {_toml(str(robot))}",
        f"controller = {_toml(str(controller))}",
        "",
    ]


def _target(t: float, task: str, position) -> list[str]:
    return [
        "[[reference.target]]",
        f"t = {_toml(round(t, 6))}",
        f"task = {_toml(task)}",
        f"position = {_toml([round(float(v), 6) for v in position])}",
        "",
    ]


def _event(t: float, **action) -> list[str]:
    lines = ["[[event]]", f"t = {_toml(round(t, 6))}"]
    lines += [f"{_key(k)} = {_toml(v)}" for k, v in action.items()]
    return [*lines, ""]


def write_base(folder: Path, robot: Path, controller: Path) -> Path:
    """The robot holding home (what :func:`~.geometry.robot_facts` reads the robot from)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "home.toml"
    path.write_text("\n".join(_header("verify-home", "the robot at home", 1.0, robot, controller)))
    return path


def _stretch(
    ee: EndEffector, facts: RobotFacts, s: VerifySettings, folder: Path, robot: Path, ctrl: Path
) -> list[Experiment]:
    def at(fraction: float) -> dict[str, float]:
        out = {}
        for j, (v, h) in _pairs(ee).items():
            lo, hi = ee.ranges.get(j, (-np.inf, np.inf))
            out[j] = round(float(np.clip(h + fraction * (v - h), lo, hi)), 6)
        return out

    near, far = at(float(s["stretch_from"])), at(float(s["stretch_fraction"]))
    travel = float(np.linalg.norm([far[j] - near[j] for j in far]))
    leg = s.derive(
        f"stretch_leg_{ee.position_task}",
        round(max(travel / float(s["stretch_speed"]), 1.0), 3),
        "s",
        f"one leg of {ee.position_task}'s stretch: its joint travel {travel:.3f} rad / stretch_speed (at least 1 s)",
    )
    legs = s.derive(
        "stretch_legs",
        4 if float(s["duration_scale"]) >= 0.5 else 2,
        "",
        "legs through the singularity: out, back, out, back (2 with duration_scale < 0.5: out and back once)",
    )
    times = [TRANSIENT + k * float(leg) for k in range(int(legs) + 1)]
    duration = times[-1] + TRANSIENT
    out = []
    for mode in MODES:
        lines = _header(
            f"verify-stretch-{ee.position_task}-{mode}",
            f"{ee.position_task} through its straightened arm and back ({mode})",
            duration,
            robot,
            ctrl,
        )
        lines += ["[controller]", f"transition = {_toml(mode)}", "", "[reference]", f"start = {_toml(near)}", ""]
        for k, t in enumerate(times):
            lines += [
                "[[reference.keyframe]]",
                f"t = {_toml(round(t, 6))}",
                f"joints = {_toml(far if k % 2 else near)}",
                "",
            ]
        path = folder / f"stretch_{ee.position_task}_{mode}.toml"
        path.write_text("\n".join(lines))
        info = {"times": times, "stretched": far, "start": near, "level": ee.level}
        out.append(Experiment(f"stretch {ee.position_task} ({mode})", "stretch", path, ee.position_task, mode, info))
    return out


def _pairs(ee: EndEffector) -> dict[str, tuple[float, float]]:
    """Per arm joint (q*, home)."""
    return {j: (v, ee.home_joints[j]) for j, v in ee.stretched.items()}


def _push_axis(ee: EndEffector) -> int:
    """The world axis least aligned with the outward direction u (the push does not stretch the arm)."""
    return int(np.argmin(np.abs(np.array(ee.direction))))


def _impedance(
    ee: EndEffector, facts: RobotFacts, s: VerifySettings, folder: Path, robot: Path, ctrl: Path, skips: list
) -> Experiment:
    scale = float(s["duration_scale"])
    d = s.derive(
        "displacement",
        round(float(np.clip(float(s["displacement_ratio"]) * ee.reach, 0.02, 0.1)), 4),
        "m",
        f"the push's expected displacement F/K: {s['displacement_ratio']} × reach {ee.reach:.3f} m, in 2–10 cm",
    )
    axis = _push_axis(ee)
    k = ee.stiffness[axis]
    # at most half of what the weakest joint of the chain can hold at its lever (the torque limits would
    # otherwise give the lower levels up, and the push would measure the saturation, not the impedance)
    capacity = min(
        (facts.efforts[j] / lever for j, lever in zip(ee.chain, ee.levers, strict=True) if lever > 1e-3),
        default=np.inf,
    )
    f = min(k * float(d), 0.5 * capacity)
    force = [0.0, 0.0, 0.0]
    force[axis] = round(f, 3)
    s.derive(
        "push_force",
        force,
        "N",
        f"K = {k:g} N/m × {d} m along world {'xyz'[axis]} on {ee.frame}, ≤ half the chain's capacity "
        f"min effort/lever = {capacity:.4g} N",
    )
    push = (TRANSIENT, TRANSIENT + float(s["push_time"]) * scale)
    lines = _header(
        f"verify-impedance-{ee.position_task}",
        f"a force on {ee.frame}, then its orientation level disabled and twisted",
        0.0,
        robot,
        ctrl,
    )
    nsc = facts.posture_task is not None and facts.task_kinds[-1] == "posture"  # (30) acts on the lowest posture level
    lines += ["[controller]", f"null_space_compliance = {_toml(nsc)}", "", "[reference]", 'start = "home"', ""]
    lines += _event(push[0], wrench={"id": "push", "link": ee.frame, "force": force}, until=push[1])
    info: dict = {"push": push, "force": force, "axis": axis, "level": ee.level, "frame": ee.frame}
    end = push[1] + TRANSIENT
    chain_k = [facts.posture_stiffness[j] for j in ee.chain if j in facts.posture_stiffness]
    if ee.orientation_task is None:
        skips.append(Skip(f"twist on {ee.frame}", "no rotation task on this frame to disable"))
    elif not chain_k or not nsc:
        skips.append(
            Skip(f"twist on {ee.frame}", "no posture level (the lowest) over its chain: no null-space compliance (30)")
        )
    else:
        efforts = [facts.efforts[j] for j in ee.chain]
        torque = min(float(s["twist_angle"]) * min(chain_k), 0.5 * min(efforts))
        tz = [0.0, 0.0, 0.0]
        tz[axis] = round(torque, 3)
        s.derive(
            "twist_torque",
            tz,
            "N m",
            f"{s['twist_angle']} rad × the chain's smallest posture stiffness {min(chain_k):g}, "
            f"≤ half its smallest effort {min(efforts):g}",
        )
        t_off = push[1] + TRANSIENT
        twist = (t_off + TRANSIENT, t_off + TRANSIENT + float(s["twist_time"]) * scale)
        lines += _event(t_off, disable=ee.orientation_task)
        lines += _event(twist[0], wrench={"id": "twist", "link": ee.frame, "torque": tz}, until=twist[1])
        info.update(twist=twist, disabled_at=t_off, torque=tz, expected_angle=abs(torque) / min(chain_k))
        end = twist[1] + float(s["twist_time"]) * scale
    lines[lines.index("duration = 0.0")] = f"duration = {_toml(round(end, 6))}"
    path = folder / f"impedance_{ee.position_task}.toml"
    path.write_text("\n".join(lines))
    return Experiment(f"impedance {ee.position_task}", "impedance", path, ee.position_task, None, info)


def _contact(ee: EndEffector, s: VerifySettings, folder: Path, robot: Path, ctrl: Path, drop: float) -> Experiment:
    """The table ``drop`` [m] lower than ``table_clearance`` below the frame (the hand below its frame)."""
    scale = float(s["duration_scale"])
    home = np.array(ee.home)
    top = home[2] - float(s["table_clearance"]) - drop
    pressed = np.array([home[0], home[1], top - float(s["table_depth"])])
    times = [t * scale for t in (1.0, 3.0, 3.5, 5.5, 6.0, 8.0)]
    lines = _header(f"verify-table-{ee.position_task}", f"{ee.frame} pressed into a table", 10.0 * scale, robot, ctrl)
    lines += ["[reference]", 'start = "home"', ""]
    for t, p in zip(times, [home, pressed, pressed, pressed, pressed, home], strict=True):
        lines += _target(t, ee.position_task, p)
    half = 0.02
    lines += [
        "[[world.object]]",
        'name = "table"',
        'shape = "box"',
        f"size = {_toml([0.08, 0.08, half])}",
        f"position = {_toml([round(float(home[0]), 6), round(float(home[1]), 6), round(top - half, 6)])}",
        "friction = 0.8",
        "",
    ]
    path = folder / f"table_{ee.position_task}.toml"
    path.write_text("\n".join(lines))
    info = {"window": (4.5 * scale, 5.5 * scale), "table_top": top, "frame": ee.frame, "drop": drop}
    return Experiment(f"contact {ee.position_task}", "contact", path, ee.position_task, None, info)


def _place_table(ee: EndEffector, s: VerifySettings, folder: Path, robot: Path, ctrl: Path, skips: list):
    """The contact experiment with the table as high as it stands clear of the robot at home (lowered in 2 cm
    steps, at most 24 cm), or None (a Skip with the last overlap)."""
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.objects import check_scenario_objects

    reason = ""
    for k in range(13):
        exp = _contact(ee, s, folder, robot, ctrl, 0.02 * k)
        try:
            check_scenario_objects(load_scenario(exp.scenario))
        except (ConfigError, SrwbcError) as exc:
            reason = str(exc)
            continue
        s.derive(
            "table_top",
            round(exp.info["table_top"], 4),
            "m",
            f"the table's top: table_clearance below {ee.frame} at home, lowered {100 * exp.info['drop']:.0f} cm "
            "to stand clear of the robot",
        )
        return exp
    skips.append(Skip(f"contact on {ee.frame}", f"no table 3–27 cm below it stands clear of the robot: {reason}"))
    return None


def paper_robot(robot: Path) -> bool:
    """Whether ``robot`` is the paper's robot file (the one the shipped sim1/sim2 run)."""
    return Path(robot).resolve() == (STATIC_CONFIG / "robot.toml").resolve()


def build_experiments(
    facts: RobotFacts, s: VerifySettings, folder: Path, robot: Path, controller: Path
) -> tuple[list[Experiment], list[Skip]]:
    """The experiments for ``facts``' robot (scenario files written into ``folder``) and what was skipped.

    Raises:
        SrwbcError: Nothing to verify (no end-effector task): one line naming the hierarchy.
    """

    if not facts.end_effectors:
        raise SrwbcError(
            f"verify: {facts.name} has no end-effector task (a translation level); its hierarchy: "
            + ", ".join(f"{n} ({k})" for n, k in zip(facts.task_names, facts.task_kinds, strict=True))
        )
    chosen = s["end_effectors"]
    names = [e.position_task for e in facts.end_effectors]
    for name in chosen:
        if name not in names:
            raise ConfigError(robot, "verify.end_effectors", f"{name!r} is not a translation task; they are: {names}")
    effectors = [e for e in facts.end_effectors if not chosen or e.position_task in chosen]
    skips: list[Skip] = []
    if facts.posture_task is None:
        skips.append(Skip("null-space compliance (30)", "the hierarchy has no posture level"))
    wanted = s["experiments"]
    experiments: list[Experiment] = []
    if "stretch" in wanted:
        for ee in effectors:
            if ee.singular_at_boundary:
                experiments += _stretch(ee, facts, s, folder, robot, controller)
            else:
                skips.append(
                    Skip(
                        f"stretch {ee.position_task}",
                        f"stretch unreachable: its arm straightened along {ee.direction_label} "
                        f"({ee.boundary:.3f} m out; joints at a limit: {', '.join(ee.limited_by) or 'none'}; "
                        f"σ_min/σ_max {ee.sigma_ratio:.3f}) reflects at most {ee.stretched_mass:.3g} kg, below the "
                        f"level's limit {ee.mass_limit:.3g} kg: the rest of the body moves the frame there",
                    )
                )
    first = effectors[0]
    if "impedance" in wanted:
        experiments.append(_impedance(first, facts, s, folder, robot, controller, skips))
    if "contact" in wanted:
        exp = _place_table(first, s, folder, robot, controller, skips)
        if exp is not None:
            experiments.append(exp)
    if "paper" not in wanted:
        pass
    elif paper_robot(robot) and float(s["duration_scale"]) == 1.0:
        for mode in MODES:
            experiments.append(
                Experiment(f"paper sim1 ({mode})", "paper_sim1", STATIC_CONFIG / "scenarios/sim1.toml", None, mode)
            )
        experiments.append(Experiment("paper sim2", "paper_sim2", STATIC_CONFIG / "scenarios/sim2.toml"))
    elif paper_robot(robot):
        skips.append(Skip("the paper's sim1/sim2", "shortened runs (duration_scale < 1) do not reproduce them"))
    return experiments, skips
