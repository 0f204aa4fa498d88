r"""The rows and errors of the joint-limit levels (kernel kind ``KIND_JOINT_LIMITS``), computed in the step.

Coordinate a of such a level watches joint k = ``qidx[a]`` with the band edges ``lim_lo[a]`` < ``lim_hi[a]``
(the band below the upper limit is [lim_hi, upper], above the lower limit [lower, lim_lo]), band width
bₐ = ``lim_band[a]`` and row scale cₐ = ``lim_scale[a]``. Position: the depth dₐ into the band (0 outside)
and the side sₐ (+1 upper, −1 lower), the row weight ρₐ = min(dₐ/bₐ, 1), the coordinate
    xₐ = cₐ X(dₐ),  X(d) = d²/(2b) for d ≤ b, b/2 + (d − b) beyond;   Jₐ = cₐ ρₐ sₐ eₖᵀ,
    J̇ₐ = (cₐ/bₐ) q̇ₖ eₖᵀ for 0 < dₐ < bₐ (0 elsewhere),
so ẋₐ = Jₐ q̇ exactly (``control/tasks/joint_limits.py`` has the same in NumPy, the reference of the tests).

Velocity (a damping band): with the velocity limit v̄ₐ = ``lim_vmax[a]`` and its band βₐ = ``lim_vband[a]``
(0: none), the velocity weight ρᵥ = min(max(0, |q̇ₖ| − (v̄ₐ − βₐ))/βₐ, 1); the row weight is max(ρₐ, ρᵥ).
A row active through ρᵥ alone has sₐ = sign(q̇ₖ) and xₐ = 0: the level's damping −D ẋ, ẋ = cₐ ρ |q̇ₖ|,
opposes the joint's motion (its joint torque ≈ −D c² ρ² q̇ₖ, whatever the side), and, once active, strict
priority keeps the levels below from accelerating it. Its J̇ is taken as the position part's only (ρᵥ
depends on q̈, which the step does not know); the numerical d/dt J̄^# of the step sees the change.

The level's SVD in ``decompose`` is taken on its nonzero rows only (``limit_level_svd``): k joints in a band
cost a Jacobi SVD of k rows, not of all m.
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.control.kernel.jit import jit
from srwbc_viz.control.kernel.linalg import svd_rows

__all__ = ["KIND_JOINT_LIMITS", "MIN_ROW_WEIGHT", "limit_level_svd", "limit_rows"]

#: The kernel code of the joint-limit kind (beside kinematics' KIND_* codes 0–3 and KIND_OTHER = −1).
KIND_JOINT_LIMITS = 4
#: A row weight below this is 0: a joint just at its band's edge would otherwise give a singular value of the
#: order of the SVD's rank tolerance, counted in the rank by one computation and not by another (its activation
#: is 0 either way: (17) starts at 5 % of the band).
MIN_ROW_WEIGHT = 1e-6


@jit
def limit_rows(w, q, dq, with_dot):
    r"""Jacobian rows (J̇ rows if ``with_dot``) and errors x̃ = x − 0 of every ``KIND_JOINT_LIMITS`` level of
    the workspace ``w`` at (q, q̇) (module docstring). Only each row's joint column is written: the others are
    zero from the workspace's allocation on (nothing else writes these rows)."""
    kind, off, qidx, J, Jdot, xerr = w.kind, w.off, w.qidx, w.J, w.Jdot, w.xerr
    lo, hi, band, scale, vmax, vband = w.lim_lo, w.lim_hi, w.lim_band, w.lim_scale, w.lim_vmax, w.lim_vband
    for i in range(kind.shape[0]):
        if kind[i] != KIND_JOINT_LIMITS:
            continue
        for a in range(off[i], off[i + 1]):
            k = qidx[a]  # (the row's other entries are zero from the start and never written)
            if with_dot:
                Jdot[a, k] = 0.0
            b = band[a]
            up = q[k] - hi[a]
            down = lo[a] - q[k]
            d = up if up > down else down
            side = 1.0 if up > down else -1.0
            if not d > 0.0:  # (also a joint without a finite range: its edges are ∓inf)
                d = 0.0
            rho = d / b if d < b else 1.0
            x = 0.0
            if d > 0.0:
                x = scale[a] * (d * d / (2.0 * b) if d <= b else 0.5 * b + (d - b))
                if with_dot and d < b:
                    Jdot[a, k] = scale[a] / b * dq[k]
            beta = vband[a]
            if beta > 0.0:
                rv = (abs(dq[k]) - (vmax[a] - beta)) / beta
                if rv > 1.0:
                    rv = 1.0
                if rv > rho:
                    if d == 0.0:
                        side = 1.0 if dq[k] >= 0.0 else -1.0
                    rho = rv
            if rho < MIN_ROW_WEIGHT:
                rho = 0.0
                if with_dot:
                    Jdot[a, k] = 0.0
            J[a, k] = scale[a] * rho * side
            xerr[a] = x


@jit
def limit_level_svd(J, Jh0, VT, act, live, nl, o, m, rows, X, RT, sv, dots, UT, sig, rtol) -> int:
    r"""The SVD (8) of a joint-limit level (rows o:o+m) for ``decompose``, on its nonzero rows alone (a row only
    for each joint in its band); returns the rank p (σ ≤ rtol·max(σ₁, largest row of Ĵ⁰ᵢ) is zero, as in
    ``decompose``) and writes sig, UT (the level's block) and VT; the rest is ``decompose``'s scratch.

    A zero row of Jᵢ is a zero row of Ĵᵢ = Jᵢ L⁻ᵀ Pᵢ₋₁, so with the k nonzero rows R: Ĵᵢ[R] = Ũ Σ Vᵀ gives
    the level's σ and V, and Uᵢ is Ũ with zeros in the other rows (what the SVD of all mᵢ rows gives, up to the
    signs of its vectors). k rows (Ĵ⁰ Pᵢ₋₁ in factored form, as a small level) cost a Jacobi SVD of k rows
    instead of mᵢ: the rows' count is the number of joints in a band, not of joints watched. Cold-started
    (the set of rows changes as joints enter and leave; k is small)."""
    n = J.shape[1]
    k = 0
    for a in range(o, o + m):
        for c in range(n):
            if J[a, c] != 0.0:
                rows[k] = a
                k += 1
                break
    for a in range(o, o + m):
        for b in range(o, o + m):
            UT[a, b] = 0.0
    scale = 0.0  # (the level's largest row of Ĵ⁰ᵢ: the rank's scale)
    for j in range(k):
        a = rows[j]
        acc = 0.0
        for c in range(n):
            X[j, c] = Jh0[a, c]
            acc += Jh0[a, c] * Jh0[a, c]
        if acc > scale:
            scale = acc
        for t in range(nl):  # X[j] = Ĵ⁰[a] − Σₜ aₜ (Ĵ⁰[a] · vₜ) vₜ
            row = live[t]
            acc = 0.0
            for c in range(n):
                acc += Jh0[a, c] * VT[row, c]
            dots[t] = acc * act[row]
        for t in range(nl):
            row = live[t]
            coef = dots[t]
            for c in range(n):
                X[j, c] -= coef * VT[row, c]
    scale = np.sqrt(scale)
    if k == 0:
        return 0
    svd_rows(X, k, n, RT, sv, False)
    p = 0
    for j in range(k):
        if sv[j] <= rtol * max(sv[0], scale) or sv[j] == 0.0:
            break
        sig[o + j] = sv[j]
        inv = 1.0 / sv[j]
        for b in range(k):
            UT[o + j, rows[b]] = RT[j, b]
        for c in range(n):
            VT[o + j, c] = X[j, c] * inv
        p += 1
    return p
