r"""The decomposition of each level: weighted SVD (8), activation (17), shaped J̄ᵢ, J̄ᵢ^#, Nᵢ (18a)–(18b).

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

Level data is stored stacked, level i in rows/columns off[i]:off[i+1] of the workspace:
  sig, act (Σm,)       σᵢ,ₖ descending and aᵢ(σᵢ,ₖ) (17); zero where k ≥ rank
  Ublk (Σm, Σm)        Uᵢ in the diagonal block of level i
  V (n, Σm)            Vᵢ in the block's columns
  (shaped J̄ᵢ = Uᵢ Aᵢ Σᵢ Vᵢᵀ Lᵀ (18a) is applied in this factored form, never formed)
  Jsh (n, Σm)          shaped J̄ᵢ^# = L⁻ᵀ Vᵢ Aᵢ Σᵢ⁻¹ Uᵢᵀ (18a)
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.control.kernel.jit import jit
from srwbc_viz.control.kernel.linalg import cholesky, lower_inverse, range_basis, svd_rows

__all__ = ["DLS", "HARD", "RANK_RTOL", "SMALL_LEVEL", "SMOOTH", "activation", "decompose"]

SMOOTH, HARD, DLS = 0, 1, 2
#: σ below RANK_RTOL·max(σ_max, the level's largest row norm of Ĵ⁰ᵢ) counts as zero (numerical rank).
RANK_RTOL = 1e-9
#: Levels up to this dimension are decomposed directly (mᵢ rows); larger ones (the posture level) in
#: an orthonormal basis of range(Pᵢ₋₁), of dimension d = rank(Pᵢ₋₁), when d < mᵢ.
SMALL_LEVEL = 6


@jit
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


@jit
def decompose(w, mode):
    r"""Per-level weighted SVD (8), activation (17) and shaped J̄ᵢ, J̄ᵢ^#, Nᵢ (18a)–(18b).

    Reads M, J, off, delta, width, identity of the workspace ``w``; writes L, Linv, Jsh, Ublk, sig, act, V,
    rank (see the module docstring) and Rwarm: the left singular vectors of this call, the warm start
    of the next (the rotations left to do are then small; identity blocks are a valid cold start).
    ``identity``: per level, whether Jᵢ = I (a posture task over all joints in order); only affects
    speed: with Pᵢ₋₁ an exact projector, such a level's J̄ᵢ^# = Uᵢ A Uᵢᵀ (below).
    """
    M, J, off, delta, width, identity = w.M, w.J, w.off, w.delta, w.width, w.identity
    L, Linv, Jsh, Ublk, sig, act, V, rank, Rwarm = w.L, w.Linv, w.Jsh, w.Ublk, w.sig, w.act, w.V, w.rank, w.Rwarm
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
        d = range_basis(P, QT) if m > SMALL_LEVEL else n
        p = 0
        # numerical rank: σ below RANK_RTOL of the level's own scale (its largest row of Ĵ⁰ᵢ, before the
        # projection) is zero. (Relative to σ_max alone, a level whose directions the levels above took
        # entirely would keep its ~1e-16 round-off as "directions".)
        scale = 0.0
        for a in range(m):
            acc = 0.0
            for c in range(n):
                acc += Jh0[o + a, c] * Jh0[o + a, c]
            if acc > scale:
                scale = acc
        scale = np.sqrt(scale)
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
                if w[j] <= RANK_RTOL * max(w[0], scale) or w[j] == 0.0:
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
                if w[j] <= RANK_RTOL * max(w[0], scale) or w[j] == 0.0:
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
