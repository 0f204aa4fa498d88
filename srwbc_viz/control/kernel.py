r"""The controller's per-step numerics as a few fused, compiled functions (numba).

Why compiled: the method is ~0.1 MFLOP a step, but a NumPy transcription makes ~200 small calls
(one 3×20 SVD alone is ~25 µs of call overhead) and takes ~1.4 ms. Here a step is one call
(``step``) on the controller's workspace (see the end of this module).

Notation (the paper's): M = L Lᵀ (Cholesky), Ĵᵢ := J̄ᵢ L⁻ᵀ, and Pᵢ := L⁻¹ Nᵢ L, so that the
recursion (18b) Nᵢ = Nᵢ₋₁ − L Vᵢ Aᵢ Vᵢᵀ L⁻¹ reads Pᵢ = Pᵢ₋₁ − Vᵢ Aᵢ Vᵢᵀ (P₀ = I) and the prioritized
Jacobian J̄ᵢ = Jᵢ Nᵢ₋₁ᵀ gives Ĵᵢ = (Jᵢ L⁻ᵀ) Pᵢ₋₁. The SVD (8) Ĵᵢ = Uᵢ Σᵢ Vᵢᵀ is computed by
one-sided Jacobi rotations (high relative accuracy, no Gram matrix, no LAPACK call), warm-started
from the previous call. A level larger than range(Pᵢ₋₁) (the posture level, whose higher levels have
taken most directions) is decomposed in an orthonormal basis of that range: a d-row problem with
d = rank(Pᵢ₋₁) (≈ n − Σ directions removed above) instead of mᵢ rows.

With activations strictly between 0 and 1, Nᵢ of (18b) is not a projector (Pᵢ can even have small
negative eigenvalues): the paper's analysis assumes A ∈ {0, 1}, and strict priority below a fading
level is approximate until the fade ends (see tests/test_control.py).

Level data is stored stacked, level i in rows/columns off[i]:off[i+1] ("its block"):
  sig, act (Σm,)       σᵢ,ₖ descending and aᵢ(σᵢ,ₖ) (17); zero where k ≥ rank
  Ublk (Σm, Σm)        Uᵢ in the diagonal block of level i
  V (n, Σm)            Vᵢ in the block's columns
  (shaped J̄ᵢ = Uᵢ Aᵢ Σᵢ Vᵢᵀ Lᵀ (18a) is applied in this factored form, never formed)
  Jsh (n, Σm)          shaped J̄ᵢ^# = L⁻ᵀ Vᵢ Aᵢ Σᵢ⁻¹ Uᵢᵀ (18a)
Every level matrix of the control law is Uᵢ f(Σ, A) Uᵢᵀ and is applied to vectors in that form.
The activation enters J̄ᵢ, J̄ᵢ^# and Nᵢ, as (18a)–(18b) say; the task inertia and its pseudoinverse
follow (13) over the directions the level retains (a > 0):
  Λᵢ = Uᵣ Σᵣ⁻² Uᵣᵀ,  Λᵢ^# = Uᵣ Σᵣ² Uᵣᵀ,  ΛᵢΛᵢ^# = Uᵣ Uᵣᵀ   (r: directions with a > 0)
so a fading direction keeps its stiffness and damping and loses authority only through J̄ᵢᵀ (τ ∝ a,
continuous). Terms built from the shaped matrices stay shaped: (J̄ᵢ J̄ᵢ^#)ᵀ = Uᵢ A² Uᵢᵀ in (23e),
μ from the shaped J̄^#; and (30) uses J̄ᵢ J̄ᵢ^# for ΛᵢΛᵢ^# (equal for A ∈ {0, 1} by (14)) so that
the posture level's external force stays continuous while a task fades. For A ∈ {0, 1} every
definition is the paper's. (Measured on sim1: the alternative Λᵢ = J̄ᵢ^#ᵀ M J̄ᵢ^# = Uᵢ A²Σ⁻² Uᵢᵀ,
which fades the gains with a⁸, doubles the tracking error of fading tasks for no smoother torque.)
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = [
    "DLS",
    "HARD",
    "KIND_OTHER",
    "KIND_PLATFORM",
    "KIND_POSTURE",
    "KIND_ROTATION",
    "KIND_TRANSLATION",
    "SMOOTH",
    "WS_FLOAT",
    "WS_INT",
    "WS_REPORTED",
    "activation",
    "apply_B",
    "cholesky",
    "control_law",
    "decompose",
    "differentiate_jsharp",
    "forward_dynamics",
    "frame_jacobians",
    "gather_rows",
    "log3",
    "lower_inverse",
    "step",
    "svd_rows",
    "task_errors",
    "workspace",
    "wrap_angle",
]

SMOOTH, HARD, DLS = 0, 1, 2
#: σ below RANK_RTOL·σ_max of its level counts as zero (numerical rank).
RANK_RTOL = 1e-9
#: Residual below which a direction is outside the range of Pᵢ (dimensionless, eigenvalues ≤ 1).
RANGE_ATOL = 1e-10
#: Levels up to this dimension are decomposed directly (mᵢ rows); larger ones (the posture level) in
#: an orthonormal basis of range(Pᵢ₋₁), of dimension d = rank(Pᵢ₋₁), when d < mᵢ.
SMALL_LEVEL = 6

# reassociation/contraction let the short dot products vectorize; no finite-math assumptions (NaN and
# inf still propagate, so a diverging state stays visible). NumPy's error model: a division by zero
# gives inf/NaN (caught by the engine's divergence check) instead of a Python exception, which keeps
# the checks out of the inner loops (5–8 % off a step in alternating bench runs).
_jit = nb.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "nsz", "arcp"}, error_model="numpy")

# Coefficient kinds of level operators Uᵢ diag(c) Uᵢᵀ.
_LAMBDA, _LAMBDA_PINV, _PROJ, _GAMMA = 0, 1, 2, 3


@_jit
def activation(sigma: float, delta: float, width: float, mode: int) -> float:
    r"""Activation aᵢ(σ) of one singular direction.

    smooth: (17), 0 below δ − h, 6Δ⁵ − 15Δ⁴ + 10Δ³ with Δ = (σ − δ + h)/h on [δ − h, δ], 1 above δ.
    hard:   1 for σ ≥ δ, else 0 (classical truncated SVD at δ).
    dls:    σ²/(σ² + λ²), λ = δ − h/2: damped least squares, half-activated where (17) is.
    """
    if mode == SMOOTH:
        if sigma < delta - width:
            return 0.0
        if sigma > delta:
            return 1.0
        x = (sigma - delta + width) / width
        return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
    if mode == HARD:
        return 1.0 if sigma >= delta else 0.0
    lam = delta - 0.5 * width
    return sigma * sigma / (sigma * sigma + lam * lam)


# Task kinds with errors computed in the kernel (tasks.py documents the coordinates).
KIND_PLATFORM, KIND_TRANSLATION, KIND_ROTATION, KIND_POSTURE, KIND_OTHER = 0, 1, 2, 3, -1


@_jit
def gather_rows(J6, dJ6, src, dst, J, Jdot, with_dot):
    """J[dst[k]] = J6 rows src[k] (J6 viewed as (6·frames, n)); the same for J̇ if ``with_dot``."""
    n = J.shape[1]
    for k in range(src.shape[0]):
        f = src[k] // 6
        a = src[k] % 6
        for c in range(n):
            J[dst[k], c] = J6[f, a, c]
        if with_dot:
            for c in range(n):
                Jdot[dst[k], c] = dJ6[f, a, c]


@_jit
def frame_jacobians(Jw, dJw, dq, p, support, J6, dJ6, with_dot):
    r"""LOCAL_WORLD_ALIGNED Jacobians of frames from the joints' WORLD Jacobian (Pinocchio's data.J).

    data.J gives the spatial velocity at the world origin: v_O = J_lin q̇, ω = J_ang q̇. A frame at
    p moves with v_p = v_O + ω × p, so J_p = [J_lin − [p]× J_ang; J_ang] on the joints supporting the
    frame (``support[f, k]`` ≠ 0), and J̇_p = [J̇_lin − [p]× J̇_ang + J_ang × ṗ ...] with ṗ = J_p,lin q̇:
    d/dt (J_ang × p) = J̇_ang × p + J_ang × ṗ.
    """
    nf, n = support.shape
    for f in range(nf):
        px, py, pz = p[f, 0], p[f, 1], p[f, 2]
        vx = 0.0
        vy = 0.0
        vz = 0.0
        for k in range(n):
            if support[f, k] == 0:
                for a in range(6):
                    J6[f, a, k] = 0.0
                    dJ6[f, a, k] = 0.0
                continue
            wx, wy, wz = Jw[3, k], Jw[4, k], Jw[5, k]
            J6[f, 0, k] = Jw[0, k] + wy * pz - wz * py
            J6[f, 1, k] = Jw[1, k] + wz * px - wx * pz
            J6[f, 2, k] = Jw[2, k] + wx * py - wy * px
            J6[f, 3, k] = wx
            J6[f, 4, k] = wy
            J6[f, 5, k] = wz
            vx += J6[f, 0, k] * dq[k]
            vy += J6[f, 1, k] * dq[k]
            vz += J6[f, 2, k] * dq[k]
        if not with_dot:
            continue
        for k in range(n):
            if support[f, k] == 0:
                continue
            wx, wy, wz = Jw[3, k], Jw[4, k], Jw[5, k]
            ax, ay, az = dJw[3, k], dJw[4, k], dJw[5, k]
            dJ6[f, 0, k] = dJw[0, k] + ay * pz - az * py + wy * vz - wz * vy
            dJ6[f, 1, k] = dJw[1, k] + az * px - ax * pz + wz * vx - wx * vz
            dJ6[f, 2, k] = dJw[2, k] + ax * py - ay * px + wx * vy - wy * vx
            dJ6[f, 3, k] = ax
            dJ6[f, 4, k] = ay
            dJ6[f, 5, k] = az


@_jit
def log3(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector ω with exp([ω]×) = R (angle in [0, π]), robust near 0 and π."""
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    theta = np.arccos(c)
    wx = 0.5 * (R[2, 1] - R[1, 2])
    wy = 0.5 * (R[0, 2] - R[2, 0])
    wz = 0.5 * (R[1, 0] - R[0, 1])  # (wx, wy, wz) = sin θ · axis
    if theta < 1e-4:
        f = 1.0 + theta * theta / 6.0
        out[0], out[1], out[2] = f * wx, f * wy, f * wz
    elif theta < np.pi - 1e-4:
        f = theta / np.sin(theta)
        out[0], out[1], out[2] = f * wx, f * wy, f * wz
    else:  # near π: axis from a aᵀ = ((R + Rᵀ)/2 − cos θ I)/(1 − cos θ)
        k = 0
        for i in range(1, 3):
            if R[i, i] > R[k, k]:
                k = i
        a = np.empty(3)
        for i in range(3):
            a[i] = 0.5 * (R[i, k] + R[k, i]) - (c if i == k else 0.0)
        norm = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        sign = 1.0 if a[0] * wx + a[1] * wy + a[2] * wz >= 0.0 else -1.0
        for i in range(3):
            out[i] = sign * theta * a[i] / norm


@_jit
def wrap_angle(x: float) -> float:
    """x wrapped to [−π, π)."""
    return (x + np.pi) % (2.0 * np.pi) - np.pi


@_jit
def task_errors(kind, slot, off, R, p, q, qidx, ref_vec, ref_rot, out):
    r"""x̃ᵢ = xᵢ − xᵢ,des of every task of a kernel kind (see tasks.py); others are left as they are.

    R (F, 3, 3), p (F, 3): frame rotations and positions; qidx: per stacked coordinate the joint
    index of posture rows; ref_vec (Σm,) vector references, ref_rot (r, 3, 3) rotation references.
    """
    Rt = np.empty((3, 3))
    w = np.empty(3)
    for i in range(kind.shape[0]):
        o = off[i]
        k = kind[i]
        f = slot[i]
        if k == KIND_TRANSLATION:
            for a in range(3):
                out[o + a] = p[f, a] - ref_vec[o + a]
        elif k == KIND_ROTATION:
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += R[f, a, c] * ref_rot[i, b, c]
                    Rt[a, b] = acc
            log3(Rt, w)
            for a in range(3):
                out[o + a] = w[a]
        elif k == KIND_PLATFORM:
            out[o] = p[f, 0] - ref_vec[o]
            out[o + 1] = p[f, 1] - ref_vec[o + 1]
            out[o + 2] = wrap_angle(np.arctan2(R[f, 1, 0], R[f, 0, 0]) - ref_vec[o + 2])
        elif k == KIND_POSTURE:
            for a in range(off[i + 1] - o):
                out[o + a] = q[qidx[o + a]] - ref_vec[o + a]


@_jit
def cholesky(A: np.ndarray, L: np.ndarray) -> None:
    """L Lᵀ = A for symmetric positive definite A; reads the upper triangle of A only."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 0.0:
            raise ValueError("inertia matrix is not positive definite")
        ljj = np.sqrt(s)
        L[j, j] = ljj
        for i in range(j + 1, n):
            s = A[j, i]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / ljj
        for i in range(j):
            L[i, j] = 0.0


@_jit
def lower_inverse(L: np.ndarray, Li: np.ndarray) -> None:
    """Li = L⁻¹ for lower-triangular L (forward substitution, no general inversion).

    Row by row, L[i, i] Li[i, :] = eᵢ − Σ_{k<i} L[i, k] Li[k, :]: every update runs along a contiguous
    row (twice as fast as column by column for n = 20).
    """
    n = L.shape[0]
    for i in range(n):
        for j in range(n):
            Li[i, j] = 0.0
        Li[i, i] = 1.0
        for k in range(i):
            lik = L[i, k]
            for j in range(k + 1):
                Li[i, j] -= lik * Li[k, j]
        inv = 1.0 / L[i, i]
        for j in range(i + 1):
            Li[i, j] *= inv


@_jit
def svd_rows(A: np.ndarray, count: int, length: int, R: np.ndarray, s: np.ndarray, warm: bool = False) -> None:
    """Thin SVD of the count×length leading block of A by one-sided (Hestenes) Jacobi on its rows.

    Rotates pairs of rows until they are mutually orthogonal: Rᵀ A = diag(s) Ṽᵀ, i.e.
    A = R diag(s) Ṽᵀ. On return A[:count, :length] holds Rᵀ A (row k = s[k] ṽₖᵀ), R[:count, :count]
    the orthogonal R and s[:count] the row norms, sorted by descending s. With ``warm``, R holds an
    orthogonal R₀ on entry and A is taken as R₀ᵀ A₀ (already rotated): the result is R = R₀ G. One-sided Jacobi has high
    relative accuracy: small singular values and their vectors are as exact as the data allow (no Gram
    matrix). Rows are contiguous, so every inner loop runs over contiguous memory.
    """
    if not warm:
        for i in range(count):
            for j in range(count):
                R[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(60):
        # squared row norms, recomputed each sweep and updated exactly by each rotation in between
        for j in range(count):
            acc = 0.0
            for k in range(length):
                acc += A[j, k] * A[j, k]
            s[j] = acc
        rotated = False
        for p in range(count - 1):
            for q in range(p + 1, count):
                gamma = 0.0
                for k in range(length):
                    gamma += A[p, k] * A[q, k]
                alpha = s[p]
                beta = s[q]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * np.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = 1.0 / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                if zeta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = c * t
                for k in range(length):
                    ap = A[p, k]
                    aq = A[q, k]
                    A[p, k] = c * ap - sn * aq
                    A[q, k] = sn * ap + c * aq
                for k in range(count):
                    rp = R[k, p]
                    rq = R[k, q]
                    R[k, p] = c * rp - sn * rq
                    R[k, q] = sn * rp + c * rq
                s[p] = alpha - t * gamma
                s[q] = beta + t * gamma
        if not rotated:
            break
    for j in range(count):
        norm = 0.0
        for k in range(length):
            norm += A[j, k] * A[j, k]
        s[j] = np.sqrt(norm)
    for i in range(count):  # selection sort, descending (count ≤ n is small)
        best = i
        for j in range(i + 1, count):
            if s[j] > s[best]:
                best = j
        if best != i:
            tmp = s[i]
            s[i] = s[best]
            s[best] = tmp
            for k in range(length):
                tmp = A[i, k]
                A[i, k] = A[best, k]
                A[best, k] = tmp
            for k in range(count):
                tmp = R[k, i]
                R[k, i] = R[k, best]
                R[k, best] = tmp


@_jit
def _range_basis(P: np.ndarray, QT: np.ndarray) -> int:
    """Orthonormal rows QT[:d] spanning the range of the symmetric matrix P; returns d (its rank).

    Pivoted modified Gram–Schmidt on the rows of P (rank-revealing): repeatedly take the row with
    the largest residual, normalise it, remove it from the others; stop when every residual is below
    RANGE_ATOL (P is dimensionless, eigenvalues ≤ 1; exactly removed directions leave ~1e-15).
    """
    n = P.shape[0]
    Rw = P.copy()
    norms = np.empty(n)
    for i in range(n):
        acc = 0.0
        for k in range(n):
            acc += Rw[i, k] * Rw[i, k]
        norms[i] = acc
    d = 0
    for _c in range(n):
        best = 0
        for i in range(1, n):
            if norms[i] > norms[best]:
                best = i
        if norms[best] <= RANGE_ATOL * RANGE_ATOL:
            break
        for k in range(n):
            QT[d, k] = Rw[best, k]
        for c in range(d):  # re-orthogonalise ("twice is enough"): P may have tiny eigenvalues
            acc = 0.0
            for k in range(n):
                acc += QT[d, k] * QT[c, k]
            for k in range(n):
                QT[d, k] -= acc * QT[c, k]
        acc = 0.0
        for k in range(n):
            acc += QT[d, k] * QT[d, k]
        inv = 1.0 / np.sqrt(acc)
        for k in range(n):
            QT[d, k] *= inv
        for i in range(n):
            acc = 0.0
            for k in range(n):
                acc += Rw[i, k] * QT[d, k]
            norms[i] = 0.0
            for k in range(n):
                Rw[i, k] -= acc * QT[d, k]
                norms[i] += Rw[i, k] * Rw[i, k]
        d += 1
    return d


@_jit
def decompose(M, J, off, delta, width, mode, L, Linv, Jsh, Ublk, sig, act, V, rank, Rwarm, identity):
    r"""Per-level weighted SVD (8), activation (17) and shaped J̄ᵢ, J̄ᵢ^#, Nᵢ (18a)–(18b).

    Args:
        M: Joint-space inertia (n, n) [upper triangle read].
        J: Stacked task Jacobians Jᵢ (Σm, n), highest priority first.
        off: Level offsets (r + 1,) into the stacked task coordinates.
        delta, width: Per level δᵢ and hᵢ (r,).
        mode: SMOOTH, HARD or DLS.
        L, Linv, Jsh, Ublk, sig, act, V, rank: outputs, see the module docstring.
        Rwarm: (Σm, Σm) block-diagonal orthogonal matrices, in: the left singular vectors of the
            previous call (a warm start: the rotations left to do are small), out: this call's.
            Only affects speed; identity blocks are a valid cold start.
        identity: (r,) per level, whether Jᵢ = I (a posture task over all joints in order). Only
            affects speed: with Pᵢ₋₁ an exact projector, such a level's J̄ᵢ^# = Uᵢ A Uᵢᵀ (below).
    """
    n = M.shape[0]
    r = off.shape[0] - 1
    msum = off[r]
    cholesky(M, L)
    lower_inverse(L, Linv)
    LinvT = Linv.T.copy()  # L⁻ᵀ, upper triangular, contiguous rows
    # Ĵ⁰ = J L⁻ᵀ: row a is Σ_k J[a, k] (row k of L⁻ᵀ), over the nonzero entries of J (a task moves
    # only the joints that carry its frame; a posture row has a single one)
    Jh0 = np.zeros((msum, n))
    for a in range(msum):
        for k in range(n):
            jak = J[a, k]
            if jak == 0.0:
                continue
            for c in range(k, n):
                Jh0[a, c] += jak * LinvT[k, c]
    P = np.eye(n)
    projector = True
    Ublk[:, :] = 0.0
    V[:, :] = 0.0
    sig[:] = 0.0
    act[:] = 0.0
    Jsh[:, :] = 0.0
    w = np.empty(n)
    vj = np.empty(n)
    Z = np.empty((n, n))  # rows: L⁻ᵀ vⱼ of the live directions
    Ul = np.empty((n, n))  # rows: (aⱼ/σⱼ) uⱼ
    Rm = np.empty((n, n))
    QT = np.empty((n, n))
    X = np.empty((n, n))
    S = np.empty((n, n))
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        d = _range_basis(P, QT) if m > SMALL_LEVEL else n
        p = 0
        if d < m:
            # Ĵᵢ = Ĵ⁰ᵢ Pᵢ₋₁ = (Ĵ⁰ᵢ Pᵢ₋₁ Q) Qᵀ with Qᵀ (d × n) an orthonormal basis of range(Pᵢ₋₁). The
            # SVD of Xᵀ = Qᵀ Pᵢ₋₁ Ĵ⁰ᵢᵀ (d × m) by rows, Rᵀ Xᵀ = Σ Ũᵀ, gives Uᵢ = Ũ and Vᵢ = Q R.
            if projector:  # Qᵀ Pᵢ₋₁ = Qᵀ
                for c in range(d):
                    for k in range(n):
                        S[c, k] = QT[c, k]
            else:
                for c in range(d):
                    for k in range(n):
                        acc = 0.0
                        for l in range(n):
                            acc += QT[c, l] * P[k, l]
                        S[c, k] = acc
            for c in range(d):
                for a in range(m):
                    acc = 0.0
                    for k in range(n):
                        acc += S[c, k] * Jh0[o + a, k]
                    X[c, a] = acc
            svd_rows(X, d, m, Rm, w)
            for j in range(d):
                if w[j] <= RANK_RTOL * w[0] or w[j] == 0.0:
                    break
                sig[o + j] = w[j]
                for a in range(m):
                    Ublk[o + a, o + j] = X[j, a] / w[j]
                for k in range(n):
                    acc = 0.0
                    for c in range(d):
                        acc += QT[c, k] * Rm[c, j]
                    V[k, o + j] = acc
                p += 1
        else:
            # Ĵᵢ = Ĵ⁰ᵢ Pᵢ₋₁ (m × n, P symmetric); its SVD by rows, Rᵀ Ĵᵢ = Σ Vᵀ, gives Uᵢ = R.
            for a in range(m):
                for c in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += Jh0[o + a, k] * P[c, k]
                    X[a, c] = acc
            # warm start from last call's rotation R₀: X ← R₀ᵀ X, then U = R₀ G
            for a in range(m):
                for c in range(n):
                    acc = 0.0
                    for b in range(m):
                        acc += Rwarm[o + b, o + a] * X[b, c]
                    S[a, c] = acc
                for b in range(m):
                    Rm[a, b] = Rwarm[o + a, o + b]
            for a in range(m):
                for c in range(n):
                    X[a, c] = S[a, c]
            svd_rows(X, m, n, Rm, w, True)
            for a in range(m):
                for j in range(m):
                    Rwarm[o + a, o + j] = Rm[a, j]
            for j in range(m):
                if w[j] <= RANK_RTOL * w[0] or w[j] == 0.0:
                    break
                sig[o + j] = w[j]
                for a in range(m):
                    Ublk[o + a, o + j] = Rm[a, j]
                for k in range(n):
                    V[k, o + j] = X[j, k] / w[j]
                p += 1
        rank[i] = p
        for j in range(p):
            act[o + j] = activation(sig[o + j], delta[i], width[i], mode)
        # Shaped J̄ᵢ^# = L⁻ᵀ (Vᵢ AΣ⁻¹ Uᵢᵀ) (18a), over directions with a > 0 (J̄ᵢ = Uᵢ AΣ Vᵢᵀ Lᵀ is
        # only ever applied in factored form)
        # Z = L⁻ᵀ Vₗ (the live directions, one contiguous row each) and Uₗ AΣ⁻¹, then
        # J̄ᵢ^# = Σₜ zₜ (aₜ/σₜ) uₜᵀ, a rank-na update along contiguous rows of Jsh
        na = 0
        for j in range(p):
            aj = act[o + j]
            if aj <= 0.0:
                continue
            coef = aj / sig[o + j]
            for a in range(m):
                Ul[na, a] = coef * Ublk[o + a, o + j]
            if identity[i] and projector and d < m:
                # Jᵢ = I and Pᵢ₋₁ a projector: Xᵀ = Qᵀ L⁻¹, so L⁻ᵀ Vᵢ = L⁻ᵀ Q R = Uᵢ Σᵢ (no product)
                for k in range(n):
                    Z[na, k] = sig[o + j] * Ublk[o + k, o + j]
            else:
                for k in range(n):
                    vj[k] = V[k, o + j]
                for rr in range(n):  # (L⁻ᵀ v)[rr] = Σ_{k ≥ rr} L⁻ᵀ[rr, k] v[k]
                    acc = 0.0
                    for k in range(rr, n):
                        acc += LinvT[rr, k] * vj[k]
                    Z[na, rr] = acc
            na += 1
        for rr in range(n):
            for t in range(na):
                z = Z[t, rr]
                for a in range(m):
                    Jsh[rr, o + a] += z * Ul[t, a]
        if i == r - 1:
            break  # the last Nᵣ is not needed
        # (18b): Pᵢ = Pᵢ₋₁ − Vᵢ Aᵢ Vᵢᵀ (an orthogonal projector while every activation is 0 or 1)
        for j in range(p):
            aj = act[o + j]
            if aj == 0.0:
                continue
            if aj < 1.0:
                projector = False
            for k in range(n):
                vk = aj * V[k, o + j]
                for c in range(n):
                    P[k, c] -= vk * V[c, o + j]


@_jit
def forward_dynamics(L, C, g, dq, tau, out):
    r"""q̈ = M⁻¹(τ − C q̇ − g) with M = L Lᵀ already factored (two triangular solves)."""
    n = L.shape[0]
    b = np.empty(n)
    for i in range(n):
        b[i] = tau[i] - g[i]
    for k in range(n):  # − C q̇, column by column (Pinocchio's C is column-major)
        dk = dq[k]
        for i in range(n):
            b[i] -= C[i, k] * dk
    for i in range(n):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
        b[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):  # Lᵀ x = y
        acc = b[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


@_jit
def differentiate_jsharp(Jsh, Jsh_prev, Jsh_dot, dt, rate_limit, has_history):
    r"""Numerical d/dt J̄^# with a slew-rate limiter (Remark 2).

    Jsh_dot ← Jsh_dot + clip((Jsh − Jsh_prev)/dt − Jsh_dot, ±rate_limit·dt), entry by entry: a jump
    of J̄^# (an SVD discontinuity at a rank change) cannot kick μ by more than rate_limit·dt per
    step. Without history (first step, after a reset) the derivative is zero. Jsh_prev ← Jsh.
    """
    n, msum = Jsh.shape
    step = rate_limit * dt
    for i in range(n):
        for j in range(msum):
            if has_history:
                raw = (Jsh[i, j] - Jsh_prev[i, j]) / dt
                change = raw - Jsh_dot[i, j]
                if change > step:
                    change = step
                elif change < -step:
                    change = -step
                Jsh_dot[i, j] += change
            else:
                Jsh_dot[i, j] = 0.0
            Jsh_prev[i, j] = Jsh[i, j]


@_jit
def _coeff(kind, s, a):
    """Coefficient of direction (σ, a) in a level operator, see the module docstring."""
    if a == 0.0:
        return 0.0
    if kind == _LAMBDA:
        return 1.0 / (s * s)
    if kind == _LAMBDA_PINV:
        return s * s
    if kind == _PROJ:
        return 1.0
    return a * a


@_jit
def _level_apply(UT, sig, act, o, m, kind, y, out):
    """out[o:o+m] = Uᵢ diag(c) Uᵢᵀ y[o:o+m] (Λᵢ, Λᵢ^#, ΛᵢΛᵢ^# or (J̄ᵢJ̄ᵢ^#)ᵀ, by ``kind``).

    UT: Ublkᵀ (row o + j is uⱼ, contiguous)."""
    for a in range(m):
        out[o + a] = 0.0
    for j in range(m):
        c = _coeff(kind, sig[o + j], act[o + j])
        if c == 0.0:
            continue
        s = 0.0
        for a in range(m):
            s += UT[o + j, o + a] * y[o + a]
        s *= c
        for a in range(m):
            out[o + a] += UT[o + j, o + a] * s


@_jit
def _mu_apply(M, C, JT, JdT, o, m, y, out, t1, t2, t3):
    r"""out[o:o+m] = μᵢ y[o:o+m] with μᵢ = J̄ᵢ^#ᵀ (C J̄ᵢ^# + M d/dt J̄ᵢ^#) (diagonal block of (12b)).

    JT, JdT: J̄^#ᵀ and d/dt J̄^#ᵀ (Σm, n); t1, t2, t3: scratch (n,)."""
    n = M.shape[0]
    _rows_combination(JT, o, m, y, t1)
    _rows_combination(JdT, o, m, y, t2)
    _mat2_vec(C, M, t1, t2, t3)
    for a in range(m):
        s = 0.0
        for k in range(n):
            s += JT[o + a, k] * t3[k]
        out[o + a] = s


@_jit
def _rows_combination(AT, o, m, y, out):
    """out = Σₐ y[o + a] AT[o + a, :] (= A[:, o:o+m] y[o:o+m] for AT = Aᵀ), along contiguous rows."""
    n = AT.shape[1]
    for k in range(n):
        out[k] = 0.0
    for a in range(m):
        ya = y[o + a]
        for k in range(n):
            out[k] += ya * AT[o + a, k]


@_jit
def _mat2_vec(C, M, x, y, out):
    r"""out = C x + M y for symmetric M, column by column (contiguous for Pinocchio's column-major
    C; M[c, k] = M[k, c])."""
    n = M.shape[0]
    for k in range(n):
        out[k] = 0.0
    for c in range(n):
        xc = x[c]
        yc = y[c]
        for k in range(n):
            out[k] += C[k, c] * xc + M[c, k] * yc


@_jit
def _gain_apply(UT, sig, act, o, m, Kbar, y, out, t1):
    """out[o:o+m] = Kᵢ y with Kᵢ = ΛᵢΛᵢ^# K̄ᵢ ΛᵢΛᵢ^# (gains projected onto controllable directions)."""
    _level_apply(UT, sig, act, o, m, _PROJ, y, t1)
    for a in range(m):
        s = 0.0
        for b in range(m):
            s += Kbar[o + a, o + b] * t1[o + b]
        out[o + a] = s
    for a in range(m):
        t1[o + a] = out[o + a]
    _level_apply(UT, sig, act, o, m, _PROJ, t1, out)


@_jit
def apply_B(J, Jsh, off, y, z):
    r"""z = B y with B = T⁻¹ of (19), by forward substitution (no matrix is formed or inverted).

    T is unit lower block-triangular with blocks Jᵢ J̄ⱼ^#, so T z = y gives
    zᵢ = yᵢ − Jᵢ Σ_{j<i} J̄ⱼ^# zⱼ (the recursion in the proof of Proposition 1). Algorithm 1 forms
    the same B explicitly (``srwbc_viz.control.transform.algorithm1``); the control law only ever
    needs B times a vector.
    """
    _apply_BT(J, Jsh.T.copy(), off, y, z)


@_jit
def _apply_BT(J, JT, off, y, z):
    """z = B y as in apply_B, with JT = J̄^#ᵀ (Σm, n) (contiguous rows)."""
    n = J.shape[1]
    r = off.shape[0] - 1
    acc = np.zeros(n)
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        for a in range(m):
            s = y[o + a]
            for k in range(n):
                s -= J[o + a, k] * acc[k]
            z[o + a] = s
        for a in range(m):
            za = z[o + a]
            for k in range(n):
                acc[k] += JT[o + a, k] * za


@_jit
def control_law(M, C, g, J, Jdot, off, L, V, Jsh, Jsh_dot, Ublk, sig, act, dq, xerr, xd_des, xdd_des,
                Kbar, Dbar, ff_on, dyn_on, fext, tau_ext, nsc, tau, F, xdt):
    r"""Joint torques of the control law (21) with the task-level laws (23a)–(23e), (24) and (30).

    τ = g + τ_μ + Σᵢ J̄ᵢᵀ Fᵢ,ctrl with τ_μ = J̄ᵀ(μ − μ̄)v, v = B ẋ, and
    Fᵢ,ctrl = Λᵢẍᵢ,des + μᵢẋᵢ,des                                  (23b, if ff_on[i])
            − Kᵢ x̃ᵢ − Dᵢ (ẋᵢ − ẋᵢ,des)                               (23c)
            + Λᵢ Σⱼ<ᵢ (Bᵢⱼ ẍⱼ,ref + Ḃᵢⱼ ẋⱼ) + μᵢ Σⱼ<ᵢ Bᵢⱼ ẋⱼ          (23d, if dyn_on[i])
            + (J̄ᵢJ̄ᵢ^#)ᵀ F^extᵢ − J̄ᵢ^#ᵀ τ^ext                         (23e)
    with ẍⱼ,ref = ẍⱼ,des + Λⱼ^#(F^extⱼ − (μⱼ + Dⱼ)ẋ̃ⱼ − Kⱼx̃ⱼ) (24). The sums over j < i are
    (B y)ᵢ − yᵢ and (Ḃ ẋ)ᵢ = −(B Ṫ v)ᵢ, evaluated by forward substitution (Ḃ = −B Ṫ B, with
    Ṫᵢⱼ = J̇ᵢ J̄ⱼ^# + Jᵢ d/dt J̄ⱼ^#).

    If ``nsc``, the last level's external force is (30): F^extᵣ = τ^ext − Σᵢ<ᵣ Jᵢᵀ ΛᵢΛᵢ^# F^extᵢ;
    otherwise it is taken from ``fext`` as given.

    Writes τ to ``tau`` (n,), Fᵢ,ctrl + ((μ − μ̄)v)ᵢ to ``F`` (Σm,) and ẋ − ẋ_des to ``xdt``.
    """
    n = M.shape[0]
    r = off.shape[0] - 1
    msum = off[r]
    # transposed copies: every level operator below reads uⱼ, J̄^# and d/dt J̄^# columns as rows
    UT = Ublk.T.copy()
    JT = Jsh.T.copy()
    JdT = Jsh_dot.T.copy()
    t1 = np.empty(n)
    t2 = np.empty(n)
    t3 = np.empty(n)
    tm = np.empty(msum)
    tm2 = np.empty(msum)
    fx = fext.copy()
    if nsc:
        o = off[r - 1]
        for k in range(n):
            fx[o + k] = tau_ext[k]
        for i in range(r - 1):
            oi = off[i]
            mi = off[i + 1] - oi
            _level_apply(UT, sig, act, oi, mi, _GAMMA, fext, tm)  # J̄ᵢJ̄ᵢ^# for ΛᵢΛᵢ^#, see above
            for k in range(n):
                s = 0.0
                for a in range(mi):
                    s += J[oi + a, k] * tm[oi + a]
                fx[o + k] -= s

    xdot = np.empty(msum)
    for a in range(msum):
        s = 0.0
        for k in range(n):
            s += J[a, k] * dq[k]
        xdot[a] = s
    for a in range(msum):
        xdt[a] = xdot[a] - xd_des[a]

    # v = B ẋ, with the running sums Σⱼ<ᵢ J̄ⱼ^# vⱼ and Σⱼ<ᵢ d/dt J̄ⱼ^# vⱼ for Ṫ v.
    v = np.empty(msum)
    Tdv = np.empty(msum)
    w_acc = np.zeros(n)
    wd_acc = np.zeros(n)
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        for a in range(m):
            s = xdot[o + a]
            st = 0.0
            for k in range(n):
                s -= J[o + a, k] * w_acc[k]
                st += Jdot[o + a, k] * w_acc[k] + J[o + a, k] * wd_acc[k]
            v[o + a] = s
            Tdv[o + a] = st
        for a in range(m):
            va = v[o + a]
            for k in range(n):
                w_acc[k] += JT[o + a, k] * va
                wd_acc[k] += JdT[o + a, k] * va
    Bdot_xdot = np.empty(msum)
    _apply_BT(J, JT, off, Tdv, Bdot_xdot)
    for a in range(msum):
        Bdot_xdot[a] = -Bdot_xdot[a]

    # ẍ_ref (24) for every level but the last, then Σⱼ<ᵢ Bᵢⱼ ẍⱼ,ref.
    kx = np.empty(msum)
    dx = np.empty(msum)
    xdd_ref = np.zeros(msum)
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        _gain_apply(UT, sig, act, o, m, Kbar, xerr, kx, tm)
        _gain_apply(UT, sig, act, o, m, Dbar, xdt, dx, tm)
        if i == r - 1:
            break
        _mu_apply(M, C, JT, JdT, o, m, xdt, tm2, t1, t2, t3)
        for a in range(m):
            tm[o + a] = fx[o + a] - tm2[o + a] - dx[o + a] - kx[o + a]
        _level_apply(UT, sig, act, o, m, _LAMBDA_PINV, tm, xdd_ref)
        for a in range(m):
            xdd_ref[o + a] += xdd_des[o + a]
    B_ref = np.empty(msum)
    _apply_BT(J, JT, off, xdd_ref, B_ref)

    # (μ v) stacked: J̄^#ᵀ (C J̄^# v + M d/dt J̄^# v); the running sums above end as J̄^# v, d/dt J̄^# v.
    _mat2_vec(C, M, w_acc, wd_acc, t1)
    mu_v = np.empty(msum)
    for a in range(msum):
        s = 0.0
        for k in range(n):
            s += JT[a, k] * t1[k]
        mu_v[a] = s

    lam_arg = np.empty(msum)
    mu_arg = np.empty(msum)
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        for a in range(m):
            la = 0.0
            ma = -v[o + a]  # μᵢ(· − vᵢ): the diagonal block μ̄ᵢvᵢ leaves τ_μ
            if ff_on[i]:
                la += xdd_des[o + a]
                ma += xd_des[o + a]
            if dyn_on[i] and i > 0:
                la += (B_ref[o + a] - xdd_ref[o + a]) + Bdot_xdot[o + a]
                ma += v[o + a] - xdot[o + a]
            lam_arg[o + a] = la
            mu_arg[o + a] = ma
        _level_apply(UT, sig, act, o, m, _LAMBDA, lam_arg, tm)
        _mu_apply(M, C, JT, JdT, o, m, mu_arg, tm2, t1, t2, t3)
        _level_apply(UT, sig, act, o, m, _GAMMA, fx, lam_arg)
        for a in range(m):
            s = 0.0
            for k in range(n):
                s += JT[o + a, k] * tau_ext[k]
            F[o + a] = tm[o + a] + tm2[o + a] + mu_v[o + a] - kx[o + a] - dx[o + a] + lam_arg[o + a] - s

    # τ = g + Σᵢ J̄ᵢᵀ Fᵢ = g + L Σᵢ Vᵢ AΣ Uᵢᵀ Fᵢ
    wv = np.zeros(n)
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        for j in range(m):
            c = act[o + j] * sig[o + j]
            if c == 0.0:
                continue
            s = 0.0
            for a in range(m):
                s += UT[o + j, o + a] * F[o + a]
            s *= c
            for k in range(n):
                wv[k] += V[k, o + j] * s
    for k in range(n):
        s = g[k]
        for c in range(k + 1):
            s += L[k, c] * wv[c]
        tau[k] = s


# ---------------------------------------------------------------------------- one call per step
# numba unboxes every array argument of a call (~0.13 µs each here), and the step's kernels take ~70
# of them. So the controller keeps its per-step arrays in two buffers, one float64 and one int64,
# laid out by `workspace`, and a step with built-in tasks is one call (`step`) that takes views of them.

#: Float arrays of the workspace, in buffer order; the first WS_REPORTED are what a step reports (one copy).
WS_FLOAT = ("sig", "act", "xerr", "xdt", "F", "delta", "width", "tau",
            "J", "Jdot", "ref_vec", "ref_rot", "xd_des", "xdd_des", "Kbar", "Dbar",
            "L", "Linv", "Jsh", "Jsh_prev", "Jsh_dot", "Ublk", "V", "Rwarm")
WS_REPORTED = 8
#: Integer arrays of the workspace (flags as 0/1).
WS_INT = ("off", "kind", "slot", "qidx", "rank", "identity", "ff_on", "dyn_on", "frame_src", "frame_dst")
(_W_SIG, _W_ACT, _W_XERR, _W_XDT, _W_F, _W_DELTA, _W_WIDTH, _W_TAU, _W_J, _W_JDOT, _W_REFV, _W_REFR, _W_XD,
 _W_XDD, _W_K, _W_D, _W_L, _W_LINV, _W_JSH, _W_JSHP, _W_JSHD, _W_U, _W_V, _W_RW) = range(len(WS_FLOAT))
(_W_OFF, _W_KIND, _W_SLOT, _W_QIDX, _W_RANK, _W_IDENT, _W_FF, _W_DYN, _W_SRC, _W_DST) = range(len(WS_INT))
_HEADER = 4  # wi[:4] = n, Σm, r, rows; then the float arrays' bounds, then the int arrays' bounds
_NF = len(WS_FLOAT)
_NI = len(WS_INT)


def workspace(n: int, msum: int, r: int, rows: int):
    """Zeroed buffers ``(ws, wi)`` and a dict of named views into them (shapes below), for a
    hierarchy of r levels, Σm task coordinates, n joints and ``rows`` frame-Jacobian rows."""
    fshape = {"sig": (msum,), "act": (msum,), "xerr": (msum,), "xdt": (msum,), "F": (msum,), "delta": (r,),
              "width": (r,), "tau": (n,), "J": (msum, n), "Jdot": (msum, n), "ref_vec": (msum,),
              "ref_rot": (r, 3, 3), "xd_des": (msum,), "xdd_des": (msum,), "Kbar": (msum, msum),
              "Dbar": (msum, msum), "L": (n, n), "Linv": (n, n), "Jsh": (n, msum), "Jsh_prev": (n, msum),
              "Jsh_dot": (n, msum), "Ublk": (msum, msum), "V": (n, msum), "Rwarm": (msum, msum)}
    ishape = {"off": (r + 1,), "kind": (r,), "slot": (r,), "qidx": (msum,), "rank": (r,), "identity": (r,),
              "ff_on": (r,), "dyn_on": (r,), "frame_src": (rows,), "frame_dst": (rows,)}
    fbounds = np.concatenate([[0], np.cumsum([int(np.prod(fshape[k])) for k in WS_FLOAT])])
    start = _HEADER + _NF + 1 + _NI + 1
    ibounds = start + np.concatenate([[0], np.cumsum([int(np.prod(ishape[k])) for k in WS_INT])])
    ws = np.zeros(int(fbounds[-1]))
    wi = np.zeros(int(ibounds[-1]), dtype=np.int64)
    wi[:_HEADER] = n, msum, r, rows
    wi[_HEADER:_HEADER + _NF + 1] = fbounds
    wi[_HEADER + _NF + 1:start] = ibounds
    views = {k: ws[fbounds[j]:fbounds[j + 1]].reshape(fshape[k]) for j, k in enumerate(WS_FLOAT)}
    views.update({k: wi[ibounds[j]:ibounds[j + 1]].reshape(ishape[k]) for j, k in enumerate(WS_INT)})
    return ws, wi, views


@_jit
def _fv(ws, wi, k):
    return ws[wi[_HEADER + k]:wi[_HEADER + k + 1]]


@_jit
def _iv(wi, k):
    b = _HEADER + _NF + 1 + k
    return wi[wi[b]:wi[b + 1]]


@_jit
def step(ws, wi, M, C, g, Jw, dJw, q, dq, T, support, J6, dJ6, fext, tau_ext, mode, dt, rate_limit, history,
         nsc):
    r"""One control step with built-in tasks: frame Jacobians (``frame_jacobians``), stacked task
    Jacobians (``gather_rows``), task errors, the decomposition, the numerical d/dt J̄^# and the
    control law, on the workspace ``(ws, wi)``; the same functions the controller calls one by one
    when a hierarchy has custom tasks. M, C, g, Jw, dJw: Pinocchio's terms; T (F, 4, 4) the task
    frames' placements; the rest as in the functions above."""
    n = wi[0]
    msum = wi[1]
    r = wi[2]
    J = _fv(ws, wi, _W_J).reshape((msum, n))
    Jdot = _fv(ws, wi, _W_JDOT).reshape((msum, n))
    L = _fv(ws, wi, _W_L).reshape((n, n))
    Jsh = _fv(ws, wi, _W_JSH).reshape((n, msum))
    Jsh_dot = _fv(ws, wi, _W_JSHD).reshape((n, msum))
    Ublk = _fv(ws, wi, _W_U).reshape((msum, msum))
    V = _fv(ws, wi, _W_V).reshape((n, msum))
    sig = _fv(ws, wi, _W_SIG)
    act = _fv(ws, wi, _W_ACT)
    xerr = _fv(ws, wi, _W_XERR)
    off = _iv(wi, _W_OFF)
    p = T[:, :3, 3]
    frame_jacobians(Jw, dJw, dq, p, support, J6, dJ6, True)
    gather_rows(J6, dJ6, _iv(wi, _W_SRC), _iv(wi, _W_DST), J, Jdot, True)
    task_errors(_iv(wi, _W_KIND), _iv(wi, _W_SLOT), off, T[:, :3, :3], p, q, _iv(wi, _W_QIDX),
                _fv(ws, wi, _W_REFV), _fv(ws, wi, _W_REFR).reshape((r, 3, 3)), xerr)
    decompose(M, J, off, _fv(ws, wi, _W_DELTA), _fv(ws, wi, _W_WIDTH), mode, L,
              _fv(ws, wi, _W_LINV).reshape((n, n)), Jsh, Ublk, sig, act, V, _iv(wi, _W_RANK),
              _fv(ws, wi, _W_RW).reshape((msum, msum)), _iv(wi, _W_IDENT))
    differentiate_jsharp(Jsh, _fv(ws, wi, _W_JSHP).reshape((n, msum)), Jsh_dot, dt, rate_limit, history)
    control_law(M, C, g, J, Jdot, off, L, V, Jsh, Jsh_dot, Ublk, sig, act, dq, xerr, _fv(ws, wi, _W_XD),
                _fv(ws, wi, _W_XDD), _fv(ws, wi, _W_K).reshape((msum, msum)),
                _fv(ws, wi, _W_D).reshape((msum, msum)), _iv(wi, _W_FF), _iv(wi, _W_DYN), fext, tau_ext, nsc,
                _fv(ws, wi, _W_TAU), _fv(ws, wi, _W_F), _fv(ws, wi, _W_XDT))
