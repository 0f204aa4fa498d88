r"""Joint-limit avoidance as a level of the hierarchy: a row per joint, active only inside a band before
its limit (``docs/architecture.md``, "Limits in the hierarchy").

Joint k with range [lₖ, uₖ] and band bₖ has the depth dₖ into its band (0 outside it)
    dₖ = max(0, qₖ − (uₖ − bₖ)) on the upper side,  dₖ = max(0, (lₖ + bₖ) − qₖ) on the lower side,
and the row weight ρₖ = min(dₖ/bₖ, 1). Its coordinate, Jacobian row and J̇ row are
    xₖ = cₖ X(dₖ),  X(d) = d²/(2b) for d ≤ b, b/2 + (d − b) beyond;   Jₖ = cₖ ρₖ sₖ eₖᵀ;
    J̇ₖ = (cₖ/bₖ) q̇ₖ eₖᵀ inside the band (0 elsewhere)
(sₖ = +1 on the upper side, −1 on the lower; ẋₖ = Jₖ q̇ exactly). The reference is x_des = 0, so the
level's impedance −K x − D ẋ pushes the joint out of the band (a joint torque ∝ d³ near the band's edge).
cₖ = 1/sqrt((M⁻¹)ₖₖ) at the model's neutral configuration normalises the rows, so a lone row's singular
value in (8) is σ ≈ ρₖ: the level's threshold δ = 1/sqrt(max_reflected_inertia) is a fraction of the band
(default limit 4: δ = 0.5, a row fully active from half-way into its band), and the activation (17) over
σ ∈ [δ − h, δ] is the quintic over the depth. A row outside its band is 0: far from every limit the level
has rank 0 and changes nothing.

Velocity limits, a damping band on the same rows: with joint k's velocity limit v̄ₖ (the model's
``velocityLimit``) and the band βₖ = ``velocity_band_ratio``·v̄ₖ, ρᵥ = min(max(0, |q̇ₖ| − (v̄ₖ − βₖ))/βₖ, 1);
the row weight is max(ρₖ, ρᵥ) and, outside the position band, sₖ = sign(q̇ₖ), xₖ = 0. The level's damping
−D ẋ then opposes the joint's motion, and a fully active row is not accelerated by the levels below.

The kernels compute these rows in the step (``kernel/limit_rows.py``, kind ``KIND_JOINT_LIMITS``); the
methods below are the same in NumPy (for the tests and for callers outside the step).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from srwbc_viz.control import kernel
from srwbc_viz.control.kernel.limit_rows import MIN_ROW_WEIGHT
from srwbc_viz.control.params import number
from srwbc_viz.control.tasks.base import Task
from srwbc_viz.control.tasks.posture import PostureTask
from srwbc_viz.errors import InvalidParameter, InvalidTask

__all__ = ["JointLimitTask"]

DEFAULT_BAND_RATIO = 0.1  # band width as a fraction of the joint's range
DEFAULT_VELOCITY_BAND_RATIO = 0.2  # velocity band as a fraction of the joint's velocity limit (0: none)


class JointLimitTask(Task):
    r"""Rows that keep joints out of their limits (module docstring). Options: ``joints`` (default: all),
    ``band_ratio`` (band as a fraction of each range, default 0.1, < 0.5), ``band`` (per-joint widths
    [rad or m], a table joint → width, overriding the ratio), ``velocity_band_ratio`` (the damping band
    [v̄ − β, v̄] of |q̇| with β = ratio·v̄, default 0.2; 0: no velocity limits). Joints without a finite range (or
    velocity limit) never activate through it."""

    kind = "joint_limits"
    kernel_kind = kernel.KIND_JOINT_LIMITS
    threshold_unit = "1 (row weight⁻²)"
    threshold_range = (1.0, 100.0, 0.5)
    error_unit = "rad"
    force_unit = "N m or N"
    task_space = False
    zero_reference = True
    options: ClassVar[dict[str, str]] = {
        "joints": "movable joints of the robot (default: all)",
        "n_joints": "the number of joints when they are not named",
        "band_ratio": f"band width as a fraction of each joint's range, 0 < ratio < 0.5 (default {DEFAULT_BAND_RATIO})",
        "band": "per-joint band widths [rad or m]: a table joint → width",
        "velocity_band_ratio": "velocity damping band as a fraction of each velocity limit, 0 ≤ ratio < 1 "
        f"(default {DEFAULT_VELOCITY_BAND_RATIO}; 0: none)",
    }

    def __init__(
        self,
        name: str,
        stiffness,
        damping,
        max_reflected_inertia: float = 4.0,
        joints: Sequence[str] | None = None,
        *,
        n_joints: int | None = None,
        band_ratio: float = DEFAULT_BAND_RATIO,
        band: Mapping[str, float] | None = None,
        velocity_band_ratio: float = DEFAULT_VELOCITY_BAND_RATIO,
        activation_width_ratio: float = 0.9,
        **kw,
    ):
        options: dict[str, Any] = {
            "joints": None if joints is None else tuple(joints),
            "band_ratio": band_ratio,
            "velocity_band_ratio": velocity_band_ratio,
        }
        if n_joints is not None:
            options["n_joints"] = n_joints
        if band is not None:
            options["band"] = dict(band)
        super().__init__(
            name,
            stiffness,
            damping,
            max_reflected_inertia,
            activation_width_ratio=activation_width_ratio,
            **options,
            **kw,
        )

    def _setup(self, options: Mapping[str, Any]) -> None:
        self.joints = options.get("joints")
        self.band_ratio = float(options.get("band_ratio", DEFAULT_BAND_RATIO))
        self.band_table = dict(options.get("band") or {})
        self.velocity_band_ratio = float(options.get("velocity_band_ratio", DEFAULT_VELOCITY_BAND_RATIO))

    @classmethod
    def check_options(cls, options: dict[str, Any]) -> dict[str, Any]:
        super().check_options(options)
        joints = options.get("joints")
        if joints is not None:
            if isinstance(joints, str) or not isinstance(joints, Sequence) or not joints:
                raise InvalidParameter("joints", "expected a non-empty array of joint names")
            if not all(isinstance(j, str) for j in joints) or len(set(joints)) != len(joints):
                raise InvalidParameter("joints", "expected distinct joint names (strings)")
            options["joints"] = tuple(joints)
        elif not isinstance(options.get("n_joints"), int) or options["n_joints"] < 1:
            raise InvalidParameter("joints", "give the joints (or n_joints for all of them)")
        if "band_ratio" in options:
            options["band_ratio"] = number(
                "band_ratio", options["band_ratio"], lambda x: 0 < x < 0.5, "0 < band_ratio < 0.5"
            )
        if "velocity_band_ratio" in options:
            options["velocity_band_ratio"] = number(
                "velocity_band_ratio",
                options["velocity_band_ratio"],
                lambda x: 0 <= x < 1,
                "0 ≤ velocity_band_ratio < 1",
            )
        band = options.get("band")
        if band is not None:
            if not isinstance(band, Mapping):
                raise InvalidParameter("band", "expected a table joint → width [rad or m]")
            options["band"] = {
                j: number(f"band.{j}", v, lambda x: 0 < x < np.inf, "> 0 [rad or m]") for j, v in band.items()
            }
        return options

    @classmethod
    def resolve_options(cls, options: dict[str, Any], links: Sequence[str], joints: Sequence[str]) -> dict[str, Any]:
        """The joints as a posture task resolves them (all by default), and the band's joints checked too."""
        options = PostureTask.resolve_options.__func__(cls, options, links, joints)
        for j in options.get("band") or {}:
            if j not in joints:
                raise InvalidParameter("joints", f"{j!r} is not a movable joint; joints: {', '.join(joints)}")
        return options

    dimension = PostureTask.dimension

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(self.joints) if self.joints is not None else super().coordinate_names

    def bind(self, model: pin.Model, frame_slots: Mapping[str, int]) -> None:
        names = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv == 1]
        joints = self.joints if self.joints is not None else tuple(names)
        if len(joints) != self.dim:
            raise InvalidTask(f"task {self.name!r}: dimension {self.dim} does not match {len(joints)} joints")
        for j in (*joints, *self.band_table):
            if j not in names:
                raise InvalidTask(f"task {self.name!r}: joint {j!r} is not in the model; joints: {', '.join(names)}")
        self.joints = tuple(joints)
        ids = [model.getJointId(j) for j in joints]
        self.index = np.array([model.joints[i].idx_v for i in ids], dtype=np.int64)
        qi = np.array([model.joints[i].idx_q for i in ids], dtype=np.int64)
        lower = np.asarray(model.lowerPositionLimit, dtype=float)[qi]
        upper = np.asarray(model.upperPositionLimit, dtype=float)[qi]
        span = upper - lower
        finite = np.isfinite(span) & (span > 0) & (span < 1e10)
        band = np.where(finite, self.band_ratio * np.where(finite, span, 0.0), 1.0)  # (unused where not finite)
        for k, j in enumerate(joints):
            if j in self.band_table:
                if not finite[k] or not self.band_table[j] < span[k] / 2:
                    raise InvalidTask(f"task {self.name!r}: band of {j!r} must be < half its range ({span[k]:g})")
                band[k] = self.band_table[j]
        self.lower_edge = np.where(finite, lower + band, -np.inf)  # the band is [lower, lower_edge]
        self.upper_edge = np.where(finite, upper - band, np.inf)  # and [upper_edge, upper]
        self.band = band
        self.finite = finite
        M = pin.crba(model, model.createData(), pin.neutral(model))  # (computeMinverse has no mimic joints)
        Minv = np.linalg.inv(np.triu(M) + np.triu(M, 1).T)
        self.scale = 1.0 / np.sqrt(np.diag(Minv)[self.index])
        vmax = np.asarray(model.velocityLimit, dtype=float)[self.index]
        vfinite = np.isfinite(vmax) & (vmax > 0) & (vmax < 1e10)
        self.velocity_limit = np.where(vfinite, vmax, np.inf)
        self.velocity_band = np.where(vfinite, self.velocity_band_ratio * np.where(vfinite, vmax, 0.0), 0.0)
        self._n = model.nv

    def fill_layout(self, ws, s: slice) -> None:
        """The kernels' per-row data of this level (rows ``s`` of the workspace; ``kernel/limit_rows.py``)."""
        ws.qidx[s] = self.index
        ws.lim_lo[s] = self.lower_edge
        ws.lim_hi[s] = self.upper_edge
        ws.lim_band[s] = self.band
        ws.lim_scale[s] = self.scale
        ws.lim_vmax[s] = np.where(np.isfinite(self.velocity_limit), self.velocity_limit, 0.0)
        ws.lim_vband[s] = self.velocity_band

    # ------------------------------------------------------------ the rows
    def depth(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dₖ, sₖ): depth into the band [rad or m] (0 outside) and the side (+1 upper, −1 lower)."""
        qk = np.asarray(q, dtype=float)[self.index]
        up = qk - self.upper_edge
        down = self.lower_edge - qk
        side = np.where(up > down, 1.0, -1.0)
        d = np.maximum(np.maximum(up, down), 0.0)
        d[~self.finite] = 0.0
        return d, side

    def velocity_weight(self, dq: np.ndarray) -> np.ndarray:
        """ρᵥ = min(max(0, |q̇ₖ| − (v̄ₖ − βₖ))/βₖ, 1) (0 without a velocity band)."""
        v = np.abs(np.asarray(dq, dtype=float)[self.index])
        beta = self.velocity_band
        with np.errstate(divide="ignore", invalid="ignore"):
            rv = np.where(beta > 0, (v - (self.velocity_limit - beta)) / np.where(beta > 0, beta, 1.0), 0.0)
        return np.clip(rv, 0.0, 1.0)

    def row_weight(self, q: np.ndarray, dq: np.ndarray | None = None) -> np.ndarray:
        """max(ρₖ, ρᵥ) ∈ [0, 1] with ρₖ = min(dₖ/bₖ, 1) (without ``dq``: ρₖ alone); 0 outside both bands."""
        d, _ = self.depth(q)
        rho = np.minimum(d / self.band, 1.0)
        return rho if dq is None else np.maximum(rho, self.velocity_weight(dq))

    def jacobian(self, dyn, out):
        d, side = self.depth(dyn.q)
        rho = np.minimum(d / self.band, 1.0)
        dq = np.asarray(dyn.dq, dtype=float)[self.index]
        rv = self.velocity_weight(dyn.dq)
        side = np.where((rv > rho) & (d == 0.0), np.where(dq >= 0.0, 1.0, -1.0), side)
        weight = np.maximum(rho, rv)
        weight[weight < MIN_ROW_WEIGHT] = 0.0  # (as the kernel: kernel/limit_rows.py)
        out[:] = 0.0
        out[np.arange(self.dim), self.index] = self.scale * weight * side

    def jacobian_dot(self, dyn, out):
        d, _ = self.depth(dyn.q)
        inside = (d > 0.0) & (d < self.band) & (self.row_weight(dyn.q, dyn.dq) >= MIN_ROW_WEIGHT)
        out[:] = 0.0
        dq = np.asarray(dyn.dq, dtype=float)[self.index]
        out[np.arange(self.dim), self.index] = np.where(inside, self.scale / self.band * dq, 0.0)

    def current(self, dyn, q):
        d, _ = self.depth(q)
        b = self.band
        return self.scale * np.where(d <= b, d * d / (2.0 * b), b / 2.0 + (d - b))

    def error(self, dyn, q, reference_position, out):
        out[:] = self.current(dyn, q) - reference_position
