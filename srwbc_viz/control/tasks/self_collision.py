r"""Self-collision avoidance as a level of the hierarchy: a row per close pair of collision shapes, active only
inside a band before contact (``docs/architecture.md``, "Limits in the hierarchy").

A pair (a, b) of convex shapes at distance d ≥ 0 has closest points p_a, p_b and the unit normal n from a to b
(Pinocchio's ``computeDistance``, coal's GJK/EPA; d < 0 is the penetration depth); the distance's gradient is
    ∂d/∂q = nᵀ (J_b(p_b) − J_a(p_a)),   J_x(p) = J_lin,x − [p]× J_ang,x
(J_lin, J_ang the parent joint's WORLD Jacobian, so J_x(p) q̇ is the velocity of the point of x at p). With the
activation distance D (default 5 cm) the depth into the band is δ = max(0, D − d), the row weight
ρ = min(δ/D, 1), and the row, its coordinate and reference are, as for the joint limits
(:mod:`.joint_limits`; D may differ per pair, ``pair_distance``),
    J = −c ρ ∂d/∂q,   x = c X(δ),  X(δ) = δ²/(2D) for δ ≤ D, D/2 + (δ − D) beyond;   x_des = 0,
so the level's impedance −K x − D ẋ pushes the pair apart (a force ∝ δ² near the band's edge, nothing outside).
c = 1/sqrt(∂d/∂q M(q)⁻¹ ∂d/∂qᵀ) [√kg] (Pinocchio's M⁻¹, only while a row is active)
normalises the row, so that a lone row's singular value in (8) is σ = ρ (M⁻¹ is recomputed once a joint moved
by ``minv_refresh`` = 0.02 rad since; a constant c, as the joint limits take at the neutral configuration, was
off by 2× for a hand pair at home): the threshold
δ_level = 1/sqrt(max_reflected_inertia) is a fraction of the band and (17) activates the row over
σ ∈ [δ_level − h, δ_level] (suggested limit 16, h/δ = 0.9: from 2.5 % to 25 % into the band, i.e. from
d = 48.75 mm to 37.5 mm; fully active, so strictly above the levels below, from there to contact).
ẋ = J q̇ holds up to the change of c and of the closest points' features; the curvature term J̇ q̇ of d is
neglected (J̇ = 0).

Rows: a fixed number (``max_pairs``, the level's dimension). A pair inside the band takes a free row and keeps
it while it stays inside (a row that changes pair is 0 at that moment: no jump); rows without a pair are 0, so
far from contact the level has rank 0 and changes nothing. Pairs beyond the band but within ``search_radius``
are measured every step (for the diagnostics and the GUI).

Which pairs are measured (the cost): a pair last measured at distance d₀ at q₀ cannot be closer now than
d₀ − Σₖ Wₚₖ |qₖ − q₀ₖ|, where Wₚₖ bounds the speed of any point of either shape per unit joint speed of joint k
on the kinematic path between the two shapes (its lever: the lengths of the joint offsets down to the shape plus
the shape's bounding sphere; 1 for a prismatic joint; 0 for the joints both shapes hang from, which move the
pair rigidly). Only pairs whose bound is within the search radius are measured again: conservative advancement
in joint space, exact (no pair enters the band unmeasured) and without a time step, so any caller (the
controller's step, a decomposition at another q) gets the same rows.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from srwbc_viz.control.dynamics import mass_matrix
from srwbc_viz.control.kernel.collision_rows import assign_rows, collision_rows, due_pairs
from srwbc_viz.control.params import number
from srwbc_viz.control.tasks.base import Task
from srwbc_viz.errors import InvalidParameter, InvalidTask

__all__ = ["CollisionReport", "SelfCollisionTask", "collision_geometry_from_urdf"]

DEFAULT_DISTANCE = 0.05  # [m] the band: rows active below this distance
DEFAULT_SEARCH_RADIUS = 0.08  # [m] pairs measured (and reported) below this distance
DEFAULT_MAX_PAIRS = 6
MINV_REFRESH = 0.02  # [rad or m] M⁻¹ of the rows' normalisation c is recomputed when a joint moved this far


def collision_geometry_from_urdf(
    urdf: str, model: pin.Model, package_dirs: Sequence[str] = (), srdf: str | None = None
) -> pin.GeometryModel:
    """The URDF's collision shapes as a Pinocchio GeometryModel (``pin.buildGeomFromUrdf``) with every pair of
    shapes on different links that are not parent and child, minus the SRDF's disabled pairs if given."""
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION, package_dirs=list(package_dirs))
    objs = geom.geometryObjects
    for a in range(len(objs)):
        for b in range(a + 1, len(objs)):
            ja, jb = objs[a].parentJoint, objs[b].parentJoint
            if ja != jb and model.parents[ja] != jb and model.parents[jb] != ja:
                geom.addCollisionPair(pin.CollisionPair(a, b))
    if srdf:
        pin.removeCollisionPairs(model, geom, str(srdf))
    return geom


class CollisionReport:
    """A self-collision level after a step (its pairs' names and points are read when asked for).

    Attributes:
        near: Names ("link_a - link_b") of the pairs within the search radius, closest first.
        near_distance: Their distances [m]; near_weight: their row weight ρ (0 outside the band).
        near_points: (k, 2, 3) their closest points in world coordinates [m] (on a, on b).
        row_pair: (max_pairs,) the pair index of each row (−1: free). row_weight: ρ of each row.
        measured: Pairs measured this step (of ``pairs``). overflow: Pairs inside the band left without a row.
        distance, search_radius: The level's band D (its default; ``pair_distance`` may change a pair's) and
            search radius [m].
    """

    __slots__ = ("_band", "_names", "_points", "distance", "measured", "near_distance", "near_index", "overflow")
    __slots__ += ("pairs", "row_pair", "row_weight", "search_radius")

    def __init__(self, task: SelfCollisionTask, near, distances, points, row_pair, row_weight, measured, overflow):
        self.near_index, self.near_distance, self._points = near, distances, points
        self._names, self._band = task.names, task.band
        self.row_pair, self.row_weight, self.measured, self.overflow = row_pair, row_weight, measured, overflow
        self.pairs, self.distance, self.search_radius = task.npairs, task.distance, task.search_radius

    @property
    def near(self) -> tuple[str, ...]:
        return tuple(self._names[p] for p in self.near_index)

    @property
    def near_weight(self) -> np.ndarray:
        return np.clip(1.0 - self.near_distance / self._band[self.near_index], 0.0, 1.0)

    @property
    def near_points(self) -> np.ndarray:
        pa, pb = self._points
        return np.stack([pa[self.near_index], pb[self.near_index]], axis=1)

    def __repr__(self) -> str:
        return f"CollisionReport(near={self.near}, near_distance={self.near_distance}, row_pair={self.row_pair})"


class _State:
    """What one RobotDynamics' evaluations remember: each pair's last measurement and the rows' pairs."""

    def __init__(self, npairs: int, n: int, rows: int):
        self.q0 = np.zeros((npairs, n))
        self.d0 = np.full(npairs, -np.inf)  # never measured: due
        self.pa = np.zeros((npairs, 3))
        self.pb = np.zeros((npairs, 3))
        self.normal = np.zeros((npairs, 3))
        self.slot = np.full(rows, -1, dtype=np.int64)
        self.key = -1
        self.due = np.zeros(npairs, dtype=np.int64)
        self.idle = False  # no pair measured and no row active at the last evaluation (J, x and report are 0)
        self.J = np.zeros((rows, n))
        self.x = np.zeros(rows)
        self.weight = np.zeros(rows)
        self.Minv = None  # M⁻¹ for the rows' normalisation, at q_minv
        self.q_minv = np.zeros(n)
        self.q_last: np.ndarray | None = None  # the q of the last evaluation (J, x, weight, report are its)
        self.report: CollisionReport | None = None

    def copy_from(self, other: _State) -> None:
        """Become a copy of ``other`` (its arrays copied; M⁻¹ is replaced, never written, so it is shared)."""
        for name in ("q0", "d0", "pa", "pb", "normal", "slot", "due", "J", "x", "weight", "q_minv"):
            getattr(self, name)[...] = getattr(other, name)
        self.idle, self.Minv, self.report = other.idle, other.Minv, other.report
        self.q_last = None if other.q_last is None else other.q_last.copy()
        self.key = -1  # evaluated again at the next update (at q_last: as it is)


class SelfCollisionTask(Task):
    r"""Rows that keep the robot's links apart (module docstring). Options: ``distance`` (the band D [m], default
    0.05), ``search_radius`` (pairs measured and reported below it [m], ≥ distance, default 0.08), ``max_pairs``
    (rows, default 6). The geometry (a ``pin.GeometryModel`` with its collision pairs, on the controller's model)
    is given to the constructor, to ``Controller(..., geometry=)`` for levels built from a configuration, or
    read from a URDF by :meth:`from_urdf`."""

    kind = "self_collision"
    threshold_unit = "1 (row weight⁻²)"
    threshold_range = (1.0, 100.0, 0.5)
    error_unit = "m"
    force_unit = "N"
    task_space = False
    zero_reference = True
    needs_geometry = True
    uses_dynamics = False  # its rows come from its own Pinocchio data: the step keeps the kernels' tree
    minv_refresh = MINV_REFRESH  # [rad or m] (an instance may set 0: M⁻¹ at every evaluation)
    options: ClassVar[dict[str, str]] = {
        "distance": f"the band [m]: a pair's row is active below this distance (default {DEFAULT_DISTANCE})",
        "search_radius": f"pairs below this distance are measured each step and reported [m] (≥ distance, "
        f"default {DEFAULT_SEARCH_RADIUS})",
        "max_pairs": f"rows of the level: pairs inside the band at once (default {DEFAULT_MAX_PAIRS})",
        "pair_distance": "the band of particular pairs [m]: a table 'link_a - link_b' → distance (either order; "
        "e.g. pairs closer at home than the band; 0: the pair is not watched; pairs the geometry does not check are "
        "ignored)",
    }

    def __init__(
        self,
        name: str,
        stiffness,
        damping,
        max_reflected_inertia: float = 16.0,
        geometry: pin.GeometryModel | None = None,
        *,
        distance: float = DEFAULT_DISTANCE,
        search_radius: float = DEFAULT_SEARCH_RADIUS,
        max_pairs: int = DEFAULT_MAX_PAIRS,
        activation_width_ratio: float = 0.9,
        **kw,
    ):
        options = {"distance": distance, "search_radius": max(search_radius, distance), "max_pairs": max_pairs}
        super().__init__(
            name,
            stiffness,
            damping,
            max_reflected_inertia,
            activation_width_ratio=activation_width_ratio,
            **options,
            **kw,
        )
        if geometry is not None:
            self.use_geometry(geometry)

    @classmethod
    def from_urdf(
        cls,
        name: str,
        stiffness,
        damping,
        urdf: str,
        model: pin.Model,
        package_dirs: Sequence[str] = (),
        srdf: str | None = None,
        **kw,
    ) -> SelfCollisionTask:
        """The level with the URDF's collision shapes (:func:`collision_geometry_from_urdf`)."""
        return cls(
            name, stiffness, damping, geometry=collision_geometry_from_urdf(urdf, model, package_dirs, srdf), **kw
        )

    def _setup(self, options: Mapping[str, Any]) -> None:
        self.distance = float(options.get("distance", DEFAULT_DISTANCE))
        self.search_radius = max(float(options.get("search_radius", DEFAULT_SEARCH_RADIUS)), self.distance)
        self.pair_distance = dict(options.get("pair_distance") or {})
        self.geometry: pin.GeometryModel | None = None
        self._states: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @classmethod
    def check_options(cls, options: dict[str, Any]) -> dict[str, Any]:
        super().check_options(options)
        for key in ("distance", "search_radius"):
            if key in options:
                options[key] = number(key, options[key], lambda x: 0 < x < 1.0, "0 < value < 1 [m]")
        if options.get("search_radius", np.inf) < options.get("distance", DEFAULT_DISTANCE):
            raise InvalidParameter("search_radius", "must be ≥ distance (the pairs in the band are measured)")
        table = options.get("pair_distance")
        if table is not None:
            if not isinstance(table, Mapping):
                raise InvalidParameter("pair_distance", "expected a table 'link_a - link_b' → distance [m]")
            for key in table:
                if not isinstance(key, str) or len(key.split(" - ")) != 2:
                    raise InvalidParameter("pair_distance", f"{key!r}: expected 'link_a - link_b'")
            options["pair_distance"] = {
                k: number(f"pair_distance.{k}", v, lambda x: 0 <= x < 1.0, "0 ≤ value < 1 [m]; 0: not watched")
                for k, v in table.items()
            }
        rows = options.get("max_pairs", DEFAULT_MAX_PAIRS)
        if isinstance(rows, bool) or not isinstance(rows, int) or not 1 <= rows <= 64:
            raise InvalidParameter("max_pairs", f"expected an integer 1 … 64, got {rows!r}")
        return options

    @classmethod
    def dimension(cls, options: Mapping[str, Any]) -> int:
        return int(options.get("max_pairs", DEFAULT_MAX_PAIRS))

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(f"pair{k}" for k in range(self.dim))

    def use_geometry(self, geometry: pin.GeometryModel) -> None:
        """The collision shapes and pairs to watch (before the controller binds the level)."""
        if not isinstance(geometry, pin.GeometryModel):
            raise InvalidTask(f"task {self.name!r}: geometry must be a pinocchio.GeometryModel, got {type(geometry)}")
        self.geometry = geometry

    # ------------------------------------------------------------ bound to a model
    def bind(self, model: pin.Model, frame_slots: Mapping[str, int]) -> None:
        gm = self.geometry
        if gm is None:
            raise InvalidTask(
                f"task {self.name!r}: a self_collision level needs the robot's collision geometry: "
                "Controller(..., geometry=pinocchio.GeometryModel) or SelfCollisionTask.from_urdf(...)"
            )
        objs = gm.geometryObjects
        for g in objs:
            if not 0 <= g.parentJoint < model.njoints:
                raise InvalidTask(f"task {self.name!r}: geometry {g.name!r} hangs from no joint of the model")
        self.model = model
        self.data = model.createData()
        self.gdata = pin.GeometryData(gm)
        n = model.nv
        self.joint = np.array([g.parentJoint for g in objs], dtype=np.int64)

        def link(g) -> str:
            frame = g.parentFrame
            return model.frames[frame].name if 0 <= frame < len(model.frames) else g.name

        # the geometry's pair index of each watched pair (a pair_distance of 0 leaves a pair unwatched)
        unwatched = {frozenset(k.split(" - ")) for k, v in self.pair_distance.items() if v == 0.0}
        all_pairs = [(cp.first, cp.second) for cp in gm.collisionPairs]
        self.pair_index = np.array(
            [p for p, (a, b) in enumerate(all_pairs) if frozenset((link(objs[a]), link(objs[b]))) not in unwatched],
            dtype=np.int64,
        )
        pairs = [all_pairs[p] for p in self.pair_index]
        self.npairs = len(pairs)
        self.first = np.array([a for a, _ in pairs], dtype=np.int64)
        self.second = np.array([b for _, b in pairs], dtype=np.int64)

        self.names = tuple(f"{link(objs[a])} - {link(objs[b])}" for a, b in pairs)
        self.band = np.full(self.npairs, self.distance)  # Dₚ [m]
        known = {frozenset(name.split(" - ")) for name in self.names}
        for key, value in self.pair_distance.items():
            links = frozenset(key.split(" - "))
            if links not in known:  # (a pair the robot's configuration excludes, or 0: not watched)
                continue
            self.band[[p for p, name in enumerate(self.names) if frozenset(name.split(" - ")) == links]] = value
        # a pair is measured each step below its band plus the search margin (search_radius − distance)
        self.radius = self.band + (self.search_radius - self.distance)
        # Pinocchio's data.J has a column per joint of the model *with* its mimic joints (nvExtended columns; a
        # mimic's column already carries its multiplier): column e adds to q̇ coordinate column_v[e]'s gradient
        ne = int(getattr(model, "nvExtended", n))
        self.column_v = np.arange(ne, dtype=np.int64)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            e0 = getattr(joint, "idx_vExtended", joint.idx_v)
            for k in range(getattr(joint, "nvExtended", joint.nv)):
                self.column_v[e0 + k] = joint.idx_v + k
        self.support = np.zeros((len(objs), ne), dtype=np.bool_)  # data.J's columns that move each shape
        for g, obj in enumerate(objs):
            for j in model.supports[obj.parentJoint]:
                if j > 0:
                    joint = model.joints[j]
                    e0 = getattr(joint, "idx_vExtended", joint.idx_v)
                    self.support[g, e0 : e0 + getattr(joint, "nvExtended", joint.nv)] = True
        self._mimic = any("Mimic" in model.joints[j].shortname() for j in range(1, model.njoints))
        self._Jw = self.data.J  # a view of Pinocchio's joint Jacobians' columns (WORLD), filled in place
        self.W = np.zeros((self.npairs, n))
        reach = [self._reach(model, g) for g in objs]
        for p, (a, b) in enumerate(pairs):
            ra, rb = reach[a], reach[b]
            for v in range(n):
                if (v in ra) != (v in rb):
                    self.W[p, v] = ra.get(v, 0.0) + rb.get(v, 0.0)
        self._n = n

    @staticmethod
    def _reach(model: pin.Model, g) -> dict[int, float]:
        """For each joint (its q̇ index) that moves shape ``g``: a bound on the speed of any point of ``g`` per
        unit speed of that joint [m/rad, or 1 for a prismatic joint]."""
        geo = g.geometry
        geo.computeLocalAABB()
        radius = float(np.linalg.norm(g.placement.act(np.asarray(geo.aabb_center)))) + float(geo.aabb_radius)
        chain = [j for j in model.supports[g.parentJoint] if j > 0]
        out: dict[int, float] = {}
        length = radius  # from the joint's origin to the farthest point of g, over the offsets below it
        for j in reversed(chain):
            joint = model.joints[j]
            prismatic = joint.shortname().startswith("JointModelP")
            # (a mimic joint moves g with its master's q̇ × its scaling: its bound adds to the master's)
            scaling = abs(float(joint.extract().scaling)) if "Mimic" in joint.shortname() else 1.0
            out[joint.idx_v] = out.get(joint.idx_v, 0.0) + scaling * (1.0 if prismatic else length)
            length += float(np.linalg.norm(model.jointPlacements[j].translation))
            if prismatic:
                lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
                extent = max(abs(lo), abs(hi))
                length += extent if np.isfinite(extent) and extent < 1e10 else 1e3
        return out

    # ------------------------------------------------------------ the rows
    def _evaluate(self, dyn) -> _State:
        """Measure the due pairs at dyn.q, assign rows, fill J and x (once per update of ``dyn``)."""
        st = self._states.get(dyn)
        if st is None:
            st = self._states[dyn] = _State(self.npairs, self._n, self.dim)
        if st.key == dyn.updates:
            return st
        st.key = dyn.updates
        q = np.ascontiguousarray(dyn.q, dtype=float)
        count = due_pairs(self.W, st.d0, st.q0, q, self.radius, st.due)
        if count == 0 and st.idle:  # far from contact: the rows stay 0 (the common case, ~1 µs)
            return st
        if st.q_last is not None and np.array_equal(q, st.q_last):  # evaluated at this q already (a step's state
            return st  # followed by decompose_at at the step's q): measuring again would give these rows
        st.q_last = q.copy()
        due = st.due[:count]
        model, data, gm, gd = self.model, self.data, self.geometry, self.gdata
        if count:
            pin.computeJointJacobians(model, data, q)
            pin.updateGeometryPlacements(model, data, gm, gd)
            d0, pa, pb, normal = st.d0, st.pa, st.pb, st.normal
            index = self.pair_index
            for p in due.tolist():
                res = pin.computeDistance(gm, gd, int(index[p]))
                d0[p] = res.min_distance
                pa[p] = res.getNearestPoint1()
                pb[p] = res.getNearestPoint2()
                normal[p] = res.normal
        rows, overflow = assign_rows(st.slot, due, st.d0, self.band, st.q0, q)
        active = rows > 0
        if active:
            if st.Minv is None or np.abs(q - st.q_minv).max() > self.minv_refresh:
                st.Minv = self._minv(q)
                st.q_minv = q.copy()
            Minv = st.Minv
            collision_rows(
                self._Jw, self.support, self.column_v, self.first, self.second, st.slot, st.pa,
                st.pb, st.normal, st.d0, self.band, Minv, st.J, st.x, st.weight,
            )  # fmt: skip
        else:
            st.J.fill(0.0)
            st.x.fill(0.0)
            st.weight.fill(0.0)
        near = due[st.d0[due] < self.radius[due]]
        near = near[np.argsort(st.d0[near])]
        st.report = CollisionReport(
            self, near, st.d0[near], (st.pa.copy(), st.pb.copy()) if near.size else (st.pa, st.pb),
            st.slot.copy(), st.weight.copy(), count, int(overflow),
        )  # fmt: skip
        st.idle = count == 0 and not active
        return st

    def _minv(self, q: np.ndarray) -> np.ndarray:
        """M(q)⁻¹ (Pinocchio's; from its CRBA where its M⁻¹ algorithm does not take the model's mimic joints:
        :func:`~srwbc_viz.control.dynamics.mass_matrix`, whose convention keeps a mimic model's M right)."""
        model, data = self.model, self.data
        if not self._mimic:
            return pin.computeMinverse(model, data, q).copy()
        return np.linalg.inv(mass_matrix(model, data, q))

    def follow(self, dyn, source) -> None:
        """Evaluate at ``dyn`` from a copy of the state of ``source`` (the controller's step): its pairs' last
        measurements, rows' pairs and M⁻¹ of the normalisation c. Both depend on the path that led to q (a row
        keeps its pair while it is inside the band; M⁻¹ is refreshed after ``minv_refresh``), so a state of its
        own (as ``decompose_at`` had) gives the same rows in another order and with c from M⁻¹ at another q:
        ~1 % in σ on TIAGo. With the copy, the rows at the step's q are the step's; elsewhere, what the next step
        would measure from there. Without a step yet: a fresh state (the rows are a function of q alone)."""
        src = self._states.get(source)
        if src is None:
            self._states.pop(dyn, None)
            return
        st = self._states.get(dyn)
        if st is None:
            st = self._states[dyn] = _State(self.npairs, self._n, self.dim)
        st.copy_from(src)

    def distances(self, q) -> np.ndarray:
        """Every pair's distance at q [m] (all measured; for checks and tests)."""
        model, data, gm, gd = self.model, self.data, self.geometry, self.gdata
        pin.updateGeometryPlacements(model, data, gm, gd, np.asarray(q, dtype=float))
        return np.array([pin.computeDistance(gm, gd, int(p)).min_distance for p in self.pair_index])

    def jacobian(self, dyn, out):
        st = self._evaluate(dyn)
        if st.idle:
            out.fill(0.0)
        else:
            out[:] = st.J

    def jacobian_dot(self, dyn, out):
        out.fill(0.0)

    def current(self, dyn, q):
        return self._evaluate(dyn).x.copy()

    def error(self, dyn, q, reference_position, out):
        st = self._evaluate(dyn)
        if st.idle:
            np.negative(reference_position, out=out)
        else:
            np.subtract(st.x, reference_position, out=out)

    def step_report(self, dyn) -> CollisionReport | None:
        st = self._states.get(dyn)
        return None if st is None else st.report
