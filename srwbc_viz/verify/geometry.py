r"""What ``verify`` needs to know of a robot to size its experiments: its end-effectors (each translation task of
its hierarchy, with the rotation task on the same frame), where each one's chain starts, how far it reaches, and
the gains the experiments are judged by.

For an end-effector on frame f (world positions at home):

* its chain: the joints that move f (Pinocchio's ``supports`` of f's parent joint), without the platform's
  (held by a platform level, or moved by its admittance: not a joint the arm straightens);
* its root r: the origin of the chain's first joint not shared by every end-effector (a shoulder, past the
  torso); its arm: the chain from there;
* its reach ℓ = Σ ‖p_{k+1} − p_k‖ over the arm's joint origins from r to f's origin [m]: the largest
  distance from r the frame can have (the arm straightened), an upper bound of the true one;
* its home distance d₀ = ‖p_f − r‖ [m];
* its boundary along a direction u: from home, gradient ascent of uᵀp_f(q) over the arm's joints (the rest at
  home), each joint kept out of the joint-limit level's band (its ``band_ratio`` + 2 % of the range inside its
  limits), the step (0.02 rad on the joint that moves most) halved whenever it does not gain, until it is below
  10⁻⁴ rad: the straightened arm q*, p* and how far p* is along u, d* = uᵀ(p* − p_f) [m]; σ_min/σ_max of the
  arm's position Jacobian there, and the joints held at their (narrowed) limits (``limited_by``);
* the direction u of its stretch, among outward (r → p_f at home) and the six world axes: of those whose q*
  makes its level reflect more than its limit (σ < δ in the controller's own decomposition (8) at q*, the rest
  of the body at home, the hierarchy above included: what the log's singular intervals are) with no limit level
  acting there (no self-collision pair, no joint in its band), the one nearest home (the least joint travel
  ‖q* − q_home‖). If none does, the stretch cannot reach a singularity: the direction reflecting the most is
  reported, and the stretch skipped.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from srwbc_viz.control.tasks.joint_limits import DEFAULT_BAND_RATIO

__all__ = ["EndEffector", "RobotFacts", "robot_facts"]


@dataclass(frozen=True)
class EndEffector:
    """One end-effector of the hierarchy (see the module for the definitions).

    Attributes:
        position_task, orientation_task: The translation task's name, the rotation task's on the same frame
            (None if there is none).
        frame: The frame both act on.
        level: The translation task's level (1-based).
        chain: The chain's joint names, root first.
        root, home: r and p_f at home [m].
        reach: ℓ [m]; ``home_distance``: d₀ [m]; ``direction``: u.
        stiffness: The translation task's K̄ diagonal [N/m].
        levers: Per chain joint ‖p_f − p_joint‖ at home [m] (a force F at the frame loads joint j with up to
            F × lever_j).
        boundary: d* [m]; ``singular_at_boundary``: whether the chain is straightened there (σ_min/σ_max);
            ``limited_by``: the arm's joints at a limit there; ``stretched``: the arm's joint values there
            (q*) [rad or m]; ``home_joints``: theirs at home.
        direction_label: u's name (outward, ±x, ±y, ±z); ``stretched_mass``: the level's largest reflected mass
            at q* [kg]; ``mass_limit``: its limit [kg]; ``candidates``: every direction tried, as the report lists;
            ``ranges``: the arm's joint ranges the stretch keeps to (out of the joint-limit level's band).
    """

    position_task: str
    orientation_task: str | None
    frame: str
    level: int
    chain: tuple[str, ...]
    root: tuple[float, float, float]
    home: tuple[float, float, float]
    reach: float
    home_distance: float
    direction: tuple[float, float, float]
    stiffness: tuple[float, ...]
    levers: tuple[float, ...] = ()
    boundary: float = 0.0
    sigma_ratio: float = 0.0
    limited_by: tuple[str, ...] = ()
    stretched: dict = field(default_factory=dict)
    home_joints: dict = field(default_factory=dict)
    direction_label: str = ""
    stretched_mass: float = 0.0
    mass_limit: float = np.inf
    candidates: tuple = ()
    ranges: dict = field(default_factory=dict)

    @property
    def singular_at_boundary(self) -> bool:
        """Whether the level reflects more than its limit at q* (the controller's own decomposition there)."""
        return self.stretched_mass > self.mass_limit


MIN_STRETCH = 0.01  # [m] a direction the arm moves its frame less than this along is not a stretch


def _directions(outward: np.ndarray):
    """The candidate directions u: outward (root → frame at home) and the six world axes."""
    yield "outward", outward
    for k, axis in enumerate("xyz"):
        for sign in (1.0, -1.0):
            e = np.zeros(3)
            e[k] = sign
            yield f"{'+' if sign > 0 else '-'}{axis}", e


def _boundary(model, q_home: np.ndarray, fid: int, arm: list[int], u: np.ndarray, margin: float):
    """(d*, σ_min/σ_max at p*, the arm's joints at a limit there, the arm's joint values there): see the module.
    Each joint stays ``margin`` × its range inside its limits (out of the joint-limit level's band)."""
    data = model.createData()
    q = q_home.copy()
    cols = [model.joints[j].idx_v for j in arm]
    bounded = [
        j for j in arm if model.joints[j].nq == 1 and np.isfinite(model.upperPositionLimit[model.joints[j].idx_q])
    ]
    idx = [model.joints[j].idx_q for j in bounded]
    lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
    lo, hi = lo + margin * (hi - lo), hi - margin * (hi - lo)

    def place(q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        return data.oMf[fid].translation.copy()

    start = place(q)
    best, step = 0.0, 0.02  # [rad] on the joint that moves most
    for _ in range(5000):
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        g = np.zeros(model.nv)
        g[cols] = J[:, cols].T @ u
        trial = pin.integrate(model, q, step / max(np.abs(g).max(), 1e-12) * g)
        trial[idx] = np.clip(trial[idx], lo, hi)
        d = float(u @ (place(trial) - start))
        if d > best + 1e-9:
            q, best = trial, d
        else:
            step *= 0.5
            if step < 1e-4:
                break
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, cols]
    sv = np.linalg.svd(J, compute_uv=False)
    at_limit = tuple(model.names[j] for j, k in zip(bounded, range(len(idx)), strict=True)
                     if min(q[idx[k]] - lo[k], hi[k] - q[idx[k]]) < 1e-3)  # fmt: skip
    ranges = {model.names[j]: (float(lo[k]), float(hi[k])) for k, j in enumerate(bounded)}
    return best, float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0, at_limit, _joint_values(model, q, arm), q, ranges


def _joint_values(model, q: np.ndarray, joints: list[int]) -> dict[str, float]:
    """Joint values as a scenario lists them [rad or m] (a continuous joint's (cos, sin) as its angle)."""
    out = {}
    for j in joints:
        jq = model.joints[j].idx_q
        out[model.names[j]] = float(np.arctan2(q[jq + 1], q[jq])) if model.joints[j].nq == 2 else float(q[jq])
    return out


@dataclass(frozen=True)
class RobotFacts:
    """The robot as ``verify`` sizes its experiments by.

    Attributes:
        name, n: The robot's name and its joints (the controller's n).
        mass: Total mass [kg].
        task_names, task_kinds: The hierarchy, top first.
        end_effectors: One per translation task.
        posture_task: The posture level's name (None without one).
        posture_stiffness: Per joint [N m/rad or N/m] (empty without a posture level).
        efforts: Per joint the motor's effort [N m or N] (inf where unlimited).
        platform_joints: The velocity-controlled joints.
    """

    name: str
    n: int
    mass: float
    task_names: tuple[str, ...]
    task_kinds: tuple[str, ...]
    end_effectors: tuple[EndEffector, ...]
    posture_task: str | None
    posture_stiffness: dict[str, float]
    efforts: dict[str, float]
    platform_joints: tuple[str, ...]


def _chain(model, frame_id: int) -> list[int]:
    """The joint ids that move a frame, root first (without the universe)."""
    return [j for j in model.supports[model.frames[frame_id].parentJoint] if j > 0]


def robot_facts(engine) -> RobotFacts:
    """The facts of ``engine``'s robot and hierarchy (an :class:`~srwbc_viz.sim.engine.Engine` at home)."""
    robot, ctrl = engine.robot, engine.controller
    model = robot.pin_model
    data = model.createData()
    q = robot.q_home.copy()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    platform = set(engine.world.platform_joints)
    movable = {j for j in range(1, model.njoints) if model.joints[j].nv > 0}
    limits = next((t for t in ctrl.tasks if t.kind == "joint_limits"), None)
    margin = (float(limits.spec.options.get("band_ratio", DEFAULT_BAND_RATIO)) if limits is not None else 0.0) + 0.02
    frames = []
    for i, task in enumerate(ctrl.tasks):
        if task.kind == "translation":
            frames.append((i, task.spec.options["frame"]))
    chains = {f: [j for j in _chain(model, model.getFrameId(f)) if j in movable] for _, f in frames}
    shared = set.intersection(*(set(c) for c in chains.values())) if len(chains) > 1 else set()
    effectors = []
    for i, frame in frames:
        fid = model.getFrameId(frame)
        chain = [j for j in chains[frame] if model.names[j] not in platform]
        arm = [j for j in chain if j not in shared] or chain
        points = [data.oMi[j].translation.copy() for j in arm] + [data.oMf[fid].translation.copy()]
        reach = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(points)))
        root, home = points[0], points[-1]
        d0 = float(np.linalg.norm(home - root))
        outward = (home - root) / d0 if d0 > 1e-9 else np.array([1.0, 0.0, 0.0])
        rotation = next(
            (t.name for t in ctrl.tasks if t.kind == "rotation" and t.spec.options.get("frame") == frame), None
        )
        K, _ = ctrl.gains(i)
        found, candidates = [], []
        for label, u in _directions(outward):
            boundary, ratio, limited, stretched, q_star, ranges = _boundary(model, q, fid, arm, u, margin)
            if boundary < MIN_STRETCH:
                continue
            dec = ctrl.decompose_at(q_star)
            sigma = dec.sigma(i)
            sigma = sigma[sigma > 0]
            mass = float(1.0 / sigma.min() ** 2) if len(sigma) else np.inf
            travel = float(np.linalg.norm(pin.difference(model, q, q_star)))
            # a limit level acting at q* (a self-collision pair or a joint in its band) would take the stretch's
            # directions itself: its rows appear within steps, not a singularity of this level
            acting = [t.name for k, t in enumerate(ctrl.tasks) if t.zero_reference and dec.rank[k] > 0]
            singular = mass > float(ctrl.max_reflected_inertia(i)) and not acting
            candidates.append({"direction": label, "travel_rad": round(travel, 3), "reflected_mass": mass,
                               "limit_levels_acting": acting, "boundary_m": round(boundary, 4)})  # fmt: skip
            found.append((singular, travel, mass, label, u, boundary, ratio, limited, stretched))
        # the nearest singular boundary (the least joint travel), else the most nearly singular one
        singular = sorted((c for c in found if c[0]), key=lambda c: c[1])
        best = singular[0] if singular else max(found, key=lambda c: c[2], default=None)
        if best is None:  # the arm cannot move its frame: nothing to stretch
            best = (False, 0.0, 0.0, "none", outward, 0.0, 1.0, (), {})
        _, _, mass, label, u, boundary, ratio, limited, stretched = best
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        effectors.append(
            EndEffector(
                position_task=ctrl.tasks[i].name,
                orientation_task=rotation,
                frame=frame,
                level=i + 1,
                chain=tuple(model.names[j] for j in chain),
                root=tuple(float(v) for v in root),
                home=tuple(float(v) for v in home),
                reach=reach,
                home_distance=d0,
                direction=tuple(float(v) for v in u),
                stiffness=tuple(float(v) for v in np.diag(K)),
                levers=tuple(float(np.linalg.norm(home - data.oMi[j].translation)) for j in chain),
                boundary=boundary,
                sigma_ratio=ratio,
                limited_by=limited,
                stretched=stretched,
                home_joints=_joint_values(model, q, arm),
                direction_label=label,
                stretched_mass=mass,
                mass_limit=float(ctrl.max_reflected_inertia(i)),
                candidates=tuple(candidates),
                ranges=ranges if found else {},
            )
        )
    posture = next((t for t in ctrl.tasks if t.kind == "posture"), None)
    stiffness: dict[str, float] = {}
    if posture is not None:
        K, _ = ctrl.gains(ctrl.index(posture.name))
        stiffness = dict(zip(posture.coordinate_names, (float(v) for v in np.diag(K)), strict=True))
    limits = robot.config.joint_limits
    efforts = {j: (limits[j].effort if limits[j].effort_limited else np.inf) for j in robot.joint_names}
    return RobotFacts(
        name=robot.config.name,
        n=robot.n,
        mass=float(pin.computeTotalMass(model)),
        task_names=tuple(ctrl.task_names),
        task_kinds=tuple(ctrl.kinds),
        end_effectors=tuple(effectors),
        posture_task=posture.name if posture is not None else None,
        posture_stiffness=stiffness,
        efforts=efforts,
        platform_joints=tuple(engine.world.platform_joints),
    )
