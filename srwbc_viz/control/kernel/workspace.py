r"""The workspace of a control step: every array the kernels read or write, declared once (``LAYOUT``).

A kernel takes the workspace ``w`` (a numba structref: one argument, whatever the number of arrays,
unboxed in < 0.5 µs) and reads ``w.J``, ``w.sig``, ... by name. The Python side (:class:`Workspace`)
holds the same arrays as NumPy views, so the controller, the diagnostics and the tests read them without
a copy. Adding an array to the kernels is one line in ``LAYOUT``.

Shapes are written in symbols: ``n`` joints, ``m`` = Σmᵢ stacked task coordinates, ``r`` levels, ``F``
task frames, ``f`` frame-Jacobian rows of the frame tasks. Level i occupies rows/columns
``off[i]:off[i+1]`` of the stacked arrays ("its block").

Fields marked ``bound`` are not allocated here: they are views of the caller's arrays (Pinocchio's M, C,
g, joint Jacobians, and the frame buffers of :class:`~srwbc_viz.control.dynamics.RobotDynamics`),
updated in place by Pinocchio before each step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numba.core import types
from numba.experimental import structref

from srwbc_viz.control.kernel.jit import jit

__all__ = ["LAYOUT", "REPORTED", "Field", "Workspace", "WorkspaceStruct"]


@dataclass(frozen=True)
class Field:
    """One array of the workspace: name, dtype ("f8" or "i8"), shape in symbols, meaning."""

    name: str
    dtype: str
    shape: tuple[str | int, ...]
    doc: str
    bound: bool = False


LAYOUT: tuple[Field, ...] = (
    # ---- what a step reports, in this order (one contiguous copy per step for the diagnostics)
    Field("sig", "f8", ("m",), "σᵢ,ₖ of (8), descending within each level; 0 beyond the rank"),
    Field("act", "f8", ("m",), "activations aᵢ(σᵢ,ₖ) of (17) (or of the hard / dls mode)"),
    Field("xerr", "f8", ("m",), "task errors x̃ᵢ = xᵢ − xᵢ,des"),
    Field("xdt", "f8", ("m",), "task error rates ẋᵢ − ẋᵢ,des"),
    Field("F", "f8", ("m",), "Fᵢ,ctrl of (23a) plus ((μ − μ̄)v)ᵢ: what J̄ᵢᵀ multiplies in (21)"),
    Field("delta", "f8", ("r",), "effective thresholds δᵢ (after enable/disable fades)"),
    Field("width", "f8", ("r",), "effective activation widths hᵢ"),
    Field("tau", "f8", ("n",), "joint torques τ of (21)"),
    Field("fext", "f8", ("m",), "F^ext_ẋᵢ: external forces collocated to the tasks (Assumption 3), world axes"),
    Field("tau_scale", "f8", ("r",), "torque limits: the factor sᵢ ∈ [0, 1] of each level's J̄ᵢᵀFᵢ (1: kept)"),
    Field(
        "tau_report",
        "f8",
        (2,),
        "torque limits: [joints clipped (the top level alone exceeds), the hierarchy's demand max |τₖ|/eₖ]",
    ),
    # ---- torque limits (kernel.torque_limits)
    Field("effort", "f8", ("n",), "per-joint |τ| limit [N m or N]; inf: unlimited"),
    Field("limits_on", "i8", (1,), "1: τ is kept within ``effort`` (kernel.torque_limits)"),
    Field("tau_lvl", "f8", ("r", "n"), "per-level torques J̄ᵢᵀFᵢ of (21) (filled while limits are on)"),
    Field(
        "tau_kept", "i8", (1,), "torque limits: the top levels never scaled (≥ 1: the limit levels, at least the first)"
    ),
    # ---- task rows and references
    Field("J", "f8", ("m", "n"), "stacked task Jacobians Jᵢ"),
    Field("Jdot", "f8", ("m", "n"), "their time derivatives J̇ᵢ"),
    Field("ref_vec", "f8", ("m",), "vector references xᵢ,des (all kernel kinds but rotation)"),
    Field("ref_rot", "f8", ("r", 3, 3), "rotation references R_des (rotation tasks)"),
    Field("xd_des", "f8", ("m",), "ẋᵢ,des"),
    Field("xdd_des", "f8", ("m",), "ẍᵢ,des"),
    Field("tau_ext", "f8", ("n",), "τ^ext: external joint torques"),
    Field("Kbar", "f8", ("m", "m"), "K̄ᵢ in the diagonal blocks"),
    Field("Dbar", "f8", ("m", "m"), "D̄ᵢ in the diagonal blocks"),
    Field("diag_gains", "i8", ("r",), "1 where K̄ᵢ and D̄ᵢ are both diagonal"),
    # ---- decomposition (8), (17), (18); matrices with a column per direction or coordinate are stored
    # transposed (one contiguous row each: the kernels' inner loops run along rows)
    Field("L", "f8", ("n", "n"), "Cholesky factor, M = L Lᵀ"),
    Field("LinvT", "f8", ("n", "n"), "L⁻ᵀ (upper triangular)"),
    Field("JshT", "f8", ("m", "n"), "(J̄^#)ᵀ: row a is column a of the shaped J̄ᵢ^# = L⁻ᵀ Vᵢ Aᵢ Σᵢ⁻¹ Uᵢᵀ (18a)"),
    Field("Jsh_prevT", "f8", ("m", "n"), "(J̄^#)ᵀ of the previous step (numerical derivative)"),
    Field("Jsh_dotT", "f8", ("m", "n"), "(d/dt J̄^#)ᵀ, rate-limited (Remark 2)"),
    Field("UT", "f8", ("m", "m"), "Uᵢᵀ in the diagonal block of level i: row o + j is uⱼ"),
    Field("VT", "f8", ("m", "n"), "Vᵢᵀ: row o + j is vⱼ"),
    Field("Rwarm", "f8", ("m", "m"), "previous left singular vectors, one per row (warm start of the Jacobi SVD)"),
    Field(
        "warm",
        "i8",
        ("r",),
        "per level: 1 if its last call's Vᵢ may seed its basis of range(Pᵢ₋₁); +2 if "
        "that call took range_basis' basis (pivots, dims: a warm start for the same pivots)",
    ),
    Field("pivots", "i8", ("r", "n"), "range_basis' pivot rows of each level's last call"),
    Field("dims", "i8", ("r",), "d = rank(Pᵢ₋₁) of each level's last call in a basis of range(Pᵢ₋₁) (else 0)"),
    Field(
        "VT_hist",
        "f8",
        (3, "m", "n"),
        "Vᵢᵀ of the last three calls, rows in the Jacobi's own (unsorted) "
        "order (a seeded level extrapolates from them)",
    ),
    Field("hist", "i8", ("r",), "how many of VT_hist hold Vᵢ of consecutive calls of the same rank (0–3)"),
    Field("order", "i8", ("n",), "scratch: rows of an unsorted SVD by descending σ"),
    # ---- scratch of the decomposition and the control law (allocated once)
    Field("Jh0", "f8", ("m", "n"), "scratch: Ĵ⁰ = J L⁻ᵀ"),
    Field("P", "f8", ("n", "n"), "scratch: Pᵢ₋₁ = L⁻¹ Nᵢ₋₁ L, formed for a level larger than SMALL_LEVEL"),
    Field("sc_nn", "f8", (7, "n", "n"), "scratch matrices (n, n) of the decomposition"),
    Field("Vt", "f8", (2, "n", "m"), "scratch: the live directions' rows transposed, plain and times aₜ (_form_P)"),
    Field("sc_n", "f8", (8, "n"), "scratch vectors (n,)"),
    Field("sc_m", "f8", (16, "m"), "scratch vectors (Σm,)"),
    Field("live", "i8", ("m",), "scratch: stacked index of each live direction (a > 0) of the levels above"),
    Field("sc_i", "i8", ("n",), "scratch integers (n,)"),
    # ---- hierarchy layout (set once)
    Field("off", "i8", ("r+1",), "level offsets into the stacked coordinates"),
    Field("kind", "i8", ("r",), "kernel kind of each level (KIND_* of kinematics; KIND_OTHER: Python)"),
    Field("slot", "i8", ("r",), "task frame of each frame task (index into the frame buffers), else −1"),
    Field("qidx", "i8", ("m",), "joint index of each posture coordinate"),
    Field("lim_lo", "f8", ("m",), "joint-limit rows: lower band edge (lower limit + band) [rad or m]; −inf: none"),
    Field("lim_hi", "f8", ("m",), "joint-limit rows: upper band edge (upper limit − band) [rad or m]; inf: none"),
    Field("lim_band", "f8", ("m",), "joint-limit rows: band width b [rad or m] (1 where unused)"),
    Field("lim_scale", "f8", ("m",), "joint-limit rows: row scale c = 1/sqrt((M⁻¹)ₖₖ) at the neutral configuration"),
    Field("lim_vmax", "f8", ("m",), "joint-limit rows: velocity limit v̄ [rad/s or m/s]"),
    Field("lim_vband", "f8", ("m",), "joint-limit rows: velocity band β (the damping band |q̇| ∈ [v̄ − β, v̄]); 0: none"),
    Field("qinv", "i8", ("m",), "of a level with identity: qinv[o + k] = the coordinate of joint k (qidx⁻¹)"),
    Field("rank", "i8", ("r",), "numerical rank pᵢ of each level"),
    Field(
        "zero_level", "i8", ("r",), "1 where the level's rows Jᵢ are all zero this step (decompose and the law skip it)"
    ),
    Field("identity", "i8", ("r",), "1 where Jᵢ = Π, a permutation of I (a posture task over all joints)"),
    Field("ff_on", "i8", ("r",), "1 where F_ff (23b) is on (off: impedance-only, Remark 2)"),
    Field("dyn_on", "i8", ("r",), "1 where F_comp^dyn (23d) is on"),
    Field("frame_src", "i8", ("f",), "row of the frame Jacobians (6·frame + axis) of each frame-task row"),
    Field("frame_dst", "i8", ("f",), "stacked row it goes to"),
    Field("frames_given", "i8", (1,), "1: J6, dJ6 come from Pinocchio (mimic joints); the step keeps them"),
    # ---- Pinocchio's terms and the task frames (bound: views of RobotDynamics' arrays)
    Field("M", "f8", ("n", "n"), "joint-space inertia (armature included)", bound=True),
    Field("C", "f8", ("n", "n"), "Coriolis matrix with Ṁ = C + Cᵀ (column-major)", bound=True),
    Field("g", "f8", ("n",), "generalized gravity", bound=True),
    Field("Jw", "f8", (6, "n"), "joint Jacobians, WORLD convention (Pinocchio's data.J)", bound=True),
    Field("dJw", "f8", (6, "n"), "their time variation (data.dJ)", bound=True),
    Field("T", "f8", ("F", 4, 4), "placements T_world_frame of the task frames", bound=True),
    Field("support", "i8", ("F", "n"), "1 where a joint moves the frame", bound=True),
    Field("J6", "f8", ("F", 6, "n"), "frame Jacobians, LOCAL_WORLD_ALIGNED", bound=True),
    Field("dJ6", "f8", ("F", 6, "n"), "their time derivatives", bound=True),
    # ---- the model's tree, for its dynamics in the kernel (set once, RobotDynamics.fill_tree)
    Field("j_parent", "i8", ("n",), "parent of joint j (−1: the world), joints in Pinocchio's order"),
    Field("j_q", "i8", ("n",), "index of joint j's coordinate in q, q̇, τ"),
    Field("j_revolute", "i8", ("n",), "1: revolute about j_axis, 0: prismatic along it"),
    Field("j_axis", "f8", ("n", 3), "joint axis in the joint frame (unit)"),
    Field("j_place", "f8", ("n", 4, 4), "placement of joint j in its parent's frame at qⱼ = 0"),
    Field("j_mass", "f8", ("n",), "mass of the body joint j carries [kg]"),
    Field("j_com", "f8", ("n", 3), "its centre of mass in the joint frame [m]"),
    Field("j_inertia", "f8", ("n", 3, 3), "its rotational inertia about the centre of mass, joint frame [kg m²]"),
    Field("j_armature", "f8", ("n",), "rotor inertia added to Mⱼⱼ [kg m² or kg]"),
    Field("f_parent", "i8", ("F",), "joint carrying each task frame (−1: the world)"),
    Field("f_place", "f8", ("F", 4, 4), "task frame placement in that joint's frame"),
    Field("gravity", "f8", (3,), "gravity vector g₀ [m/s²], world axes"),
    Field("oMi", "f8", ("n", 4, 4), "scratch: joint placements T_world_joint"),
    Field("j_vel", "f8", ("n", 6), "scratch: spatial velocity of each joint's body (world, at the origin)"),
    Field("j_IC", "f8", ("n", 6, 6), "scratch: spatial inertia of each joint's subtree (world)"),
    Field("j_BC", "f8", ("n", 6, 6), "scratch: its Coriolis operator Σ B (see kernel.rigid_body)"),
    Field("j_sc", "f8", (6, 6), "scratch: spatial vectors"),
)

#: The fields a step reports (the head of the float buffer).
REPORTED = ("sig", "act", "xerr", "xdt", "F", "delta", "width", "tau", "fext", "tau_scale", "tau_report")
assert tuple(f.name for f in LAYOUT[: len(REPORTED)]) == REPORTED


#: Every array of the workspace starts on a 64-byte boundary. The kernels are compiled with reassociation
#: (``kernel/jit.py``): a vectorized loop peels its first elements up to an aligned address, so where an
#: array starts decides the order of a sum's terms. Without this, the same step gave results differing by
#: ~1e-13 between processes whose other allocations differed (a live run and its headless rerun).
ALIGN = 64  # [bytes]


def _padded(size: int) -> int:
    """``size`` elements of 8 bytes rounded up to whole ALIGN-byte blocks."""
    per = ALIGN // 8
    return -(-size // per) * per


def _aligned_zeros(size: int, dtype) -> np.ndarray:
    """Zeros of ``size`` 8-byte elements whose first element is at an ALIGN-byte boundary."""
    raw = np.zeros(size + ALIGN // 8, dtype=dtype)
    skip = (-raw.ctypes.data % ALIGN) // 8
    return raw[skip : skip + size]


@structref.register
class WorkspaceType(types.StructRef):
    """numba type of the workspace: one member per LAYOUT field."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class WorkspaceStruct(structref.StructRefProxy):
    """The workspace as the kernels see it (members named as in LAYOUT)."""


structref.define_proxy(WorkspaceStruct, WorkspaceType, [f.name for f in LAYOUT])


@jit
def _new_struct(*arrays):
    return WorkspaceStruct(*arrays)


def _shape(shape: tuple[str | int, ...], dims: Mapping[str, int]) -> tuple[int, ...]:
    out = []
    for s in shape:
        if isinstance(s, int):
            out.append(s)
        elif "+" in s:
            sym, extra = s.split("+")
            out.append(dims[sym] + int(extra))
        else:
            out.append(dims[s])
    return tuple(out)


class Workspace:
    """The arrays of one controller: NumPy views (attributes named as in LAYOUT) and ``struct``, the
    same arrays as the kernels' typed view.

    Args:
        n, m, r, frames, rows: The dimensions (joints, Σmᵢ, levels, task frames, frame-task rows).
        bound: The bound fields' arrays (shapes as in LAYOUT).

    Attributes:
        struct: What the kernels take.
        reported: The contiguous head of the float buffer holding the REPORTED fields (each padded to ALIGN).
        slices: Slice of each REPORTED field in ``reported``.
    """

    def __init__(self, n: int, m: int, r: int, frames: int, rows: int, bound: Mapping[str, np.ndarray]):
        dims = {"n": n, "m": m, "r": r, "F": frames, "f": rows}
        self.dims = dims
        own = [f for f in LAYOUT if not f.bound]
        sizes = {f.name: int(np.prod(_shape(f.shape, dims))) for f in own}
        floats = [f for f in own if f.dtype == "f8"]
        ints = [f for f in own if f.dtype == "i8"]
        fbuf = _aligned_zeros(sum(_padded(sizes[f.name]) for f in floats), np.float64)
        ibuf = _aligned_zeros(sum(_padded(sizes[f.name]) for f in ints), np.int64)
        arrays: dict[str, np.ndarray] = {}
        for fields, buf in ((floats, fbuf), (ints, ibuf)):
            start = 0
            for f in fields:
                size = sizes[f.name]
                arrays[f.name] = buf[start : start + size].reshape(_shape(f.shape, dims))
                start += _padded(size)
        for f in LAYOUT:
            if not f.bound:
                continue
            arr = bound[f.name]
            expected = _shape(f.shape, dims)
            if arr.shape != expected or arr.dtype != np.dtype(f.dtype):
                raise ValueError(
                    f"workspace field {f.name}: expected {f.dtype} {expected}, got {arr.dtype} {arr.shape}"
                )
            arrays[f.name] = arr
        for name, arr in arrays.items():
            setattr(self, name, arr)
        self.reported = fbuf[: sum(_padded(sizes[name]) for name in REPORTED)]
        self.slices: dict[str, slice] = {}
        start = 0
        for name in REPORTED:
            self.slices[name] = slice(start, start + sizes[name])
            start += _padded(sizes[name])
        self.struct = _new_struct(*(arrays[f.name] for f in LAYOUT))
