r"""The decomposition of each level: weighted SVD (8), activation (17), shaped J̄ᵢ, J̄ᵢ^#, Nᵢ (18a)–(18b).

Notation (the paper's): M = L Lᵀ (Cholesky), Ĵᵢ := J̄ᵢ L⁻ᵀ, and Pᵢ := L⁻¹ Nᵢ L, so that the
recursion (18b) Nᵢ = Nᵢ₋₁ − L Vᵢ Aᵢ Vᵢᵀ L⁻¹ reads Pᵢ = Pᵢ₋₁ − Vᵢ Aᵢ Vᵢᵀ (P₀ = I) and the prioritized
Jacobian J̄ᵢ = Jᵢ Nᵢ₋₁ᵀ gives Ĵᵢ = (Jᵢ L⁻ᵀ) Pᵢ₋₁. The SVD (8) Ĵᵢ = Uᵢ Σᵢ Vᵢᵀ is computed by
one-sided Jacobi rotations (high relative accuracy, no Gram matrix, no LAPACK call), warm-started
from the previous call. A level larger than range(Pᵢ₋₁) (the posture level, whose higher levels have
taken most directions) is decomposed in an orthonormal basis of that range: a d-row problem with
d = rank(Pᵢ₋₁) (≈ n − Σ directions removed above) instead of mᵢ rows.

Pᵢ₋₁ is kept in factored form, Pᵢ₋₁ = I − Σⱼ aⱼ vⱼ vⱼᵀ over the live directions (a > 0) of the
levels above (the unrolled recursion (18b), the same matrix): a small level needs only
Ĵ⁰ᵢ Pᵢ₋₁ = Ĵ⁰ᵢ − Σⱼ aⱼ (Ĵ⁰ᵢ vⱼ) vⱼᵀ (2 mᵢ n k products for k live directions instead of the n² of
each update of an explicit Pᵢ); Pᵢ₋₁ is formed only for a level larger than SMALL_LEVEL.

With activations strictly between 0 and 1, Nᵢ of (18b) is not a projector (Pᵢ can even have small
negative eigenvalues): the paper's analysis assumes A ∈ {0, 1}, and strict priority below a fading
level is approximate until the fade ends (see tests/test_control.py).

Level data is stored stacked, level i in rows/columns off[i]:off[i+1] of the workspace:
  sig, act (Σm,)       σᵢ,ₖ descending and aᵢ(σᵢ,ₖ) (17); zero where k ≥ rank
  UT (Σm, Σm)          Uᵢᵀ in the diagonal block of level i (row o + j: uⱼ)
  VT (Σm, n)           Vᵢᵀ (row o + j: vⱼ)
  (shaped J̄ᵢ = Uᵢ Aᵢ Σᵢ Vᵢᵀ Lᵀ (18a) is applied in this factored form, never formed)
  JshT (Σm, n)         (J̄ᵢ^#)ᵀ, shaped J̄ᵢ^# = L⁻ᵀ Vᵢ Aᵢ Σᵢ⁻¹ Uᵢᵀ (18a)
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.control.kernel.jit import jit
from srwbc_viz.control.kernel.limit_rows import KIND_JOINT_LIMITS, limit_level_svd
from srwbc_viz.control.kernel.linalg import cholesky, lower_inverse, range_basis, svd_rows
from srwbc_viz.control.transitions import code_of

__all__ = ["DLS", "HARD", "RANK_RTOL", "SMALL_LEVEL", "SMOOTH", "activation", "decompose"]

#: The transition modes' codes (the registry is ``control/transitions.py``; ``activation`` branches on them).
SMOOTH, HARD, DLS = code_of("smooth"), code_of("hard"), code_of("dls")
#: σ below RANK_RTOL·max(σ_max, the level's largest row norm of Ĵ⁰ᵢ) counts as zero (numerical rank).
RANK_RTOL = 1e-9
#: Levels up to this dimension are decomposed directly (mᵢ rows); larger ones (the posture level) in
#: an orthonormal basis of range(Pᵢ₋₁), of dimension d = rank(Pᵢ₋₁), when d < mᵢ.
SMALL_LEVEL = 6
#: |cos| above which a pair of nearly orthogonal rows is rotated in svd_rows' first sweeps (see there).
COARSE = 1e-8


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
    # DLS (the registry's codes are checked distinct, so this is the remaining mode)
    lam = delta - 0.5 * width
    return sigma * sigma / (sigma * sigma + lam * lam)


@jit
def _form_P(VT, act, live, nl, P, Vt):
    r"""P = I − Σₜ aₜ vₜ vₜᵀ over the live directions ``live[:nl]`` (rows of VT), the recursion (18b)
    unrolled. Each entry is one dot product over the directions, on their transposed rows
    (Vt[0][k, t] = vₜ[k], Vt[1][k, t] = aₜ vₜ[k]): the upper triangle, mirrored (P is symmetric).
    For n = 20 and 15 directions 1.2 µs, where rank-one updates of full rows took 1.9."""
    n = P.shape[0]
    V, Va = Vt[0], Vt[1]
    for t in range(nl):
        row = live[t]
        vt = VT[row]
        at = act[row]
        for k in range(n):
            V[k, t] = vt[k]
            Va[k, t] = at * vt[k]
    for k in range(n):
        vak = Va[k]
        for c in range(k, n):
            vc = V[c]
            acc = 0.0
            for t in range(nl):
                acc += vak[t] * vc[t]
            x = (1.0 if c == k else 0.0) - acc
            P[k, c] = x
            P[c, k] = x


@jit
def _warm_basis(VT, VT_hist, hist, extrapolate, o, count, live, nl, QT) -> bool:
    r"""QT[:count] ← an orthonormal basis of (the projector) Pᵢ₋₁ = I − Σₜ vₜ vₜᵀ (live directions, all
    with a = 1) applied to a prediction of this call's Vᵢ: last call's (VT_hist[0], or VT's rows
    o:o+count if ``hist`` is 0), with ``extrapolate`` its linear or quadratic extrapolation from the
    calls before. The range of Pᵢ₋₁ in a basis close to this call's right singular vectors, so that the
    Jacobi SVD has few pairs left to rotate (TIAGo's posture level: median |cos| 3e-9 from last call's,
    2e-14 extrapolated). Any count independent vectors of range(Pᵢ₋₁) give the same SVD; a poor
    prediction only costs rotations. One projection, one pass of modified Gram–Schmidt (the rows are
    nearly orthonormal); False (take range_basis) if a direction is nearly lost."""
    n = VT.shape[1]
    V0, V1, V2 = VT_hist[0], VT_hist[1], VT_hist[2]
    for c in range(count):
        q = QT[c]
        if hist == 0:
            v0 = VT[o + c]
            for k in range(n):
                q[k] = v0[k]
        elif extrapolate and hist >= 3:
            v0, v1, v2 = V0[o + c], V1[o + c], V2[o + c]
            for k in range(n):
                q[k] = 3.0 * (v0[k] - v1[k]) + v2[k]
        elif extrapolate and hist == 2:
            v0, v1 = V0[o + c], V1[o + c]
            for k in range(n):
                q[k] = 2.0 * v0[k] - v1[k]
        else:
            v0 = V0[o + c]
            for k in range(n):
                q[k] = v0[k]
        acc = 0.0
        for k in range(n):
            acc += q[k] * q[k]
        before = acc
        for t in range(nl):  # Pᵢ₋₁ q (a projector here: the live directions are orthonormal)
            vt = VT[live[t]]
            acc = 0.0
            for k in range(n):
                acc += q[k] * vt[k]
            for k in range(n):
                q[k] -= acc * vt[k]
        for b in range(c):
            qb = QT[b]
            acc = 0.0
            for k in range(n):
                acc += q[k] * qb[k]
            for k in range(n):
                q[k] -= acc * qb[k]
        acc = 0.0
        for k in range(n):
            acc += q[k] * q[k]
        if not acc > 0.25 * before:  # the prediction lies mostly outside this range, or on the others
            return False
        inv = 1.0 / np.sqrt(acc)
        for k in range(n):
            q[k] *= inv
    return True


@jit
def _complement_jsharp(L, VT, live, nl, UT, act, o, d, qidx, qinv, W, JshT):
    r"""(J̄^#)ᵀ of an identity level (Jᵢ = Π, m = n) below a projector: Π (I − W Wᵀ − Σⱼ (1 − aⱼ) ũⱼ ũⱼᵀ)
    with W (rows) an orthonormal basis of {L vₜ : t live} (modified Gram–Schmidt, twice), uⱼ, aⱼ the
    level's d directions (rows o + j of UT) and ũⱼ = Πᵀ uⱼ (in joint order: ũⱼ[k] = uⱼ[qinv[k]]).
    Row a of the result is row qidx[a] of the bracket. W: scratch (n, n)."""
    n = L.shape[0]
    for t in range(nl):
        vt = VT[live[t]]
        wt = W[t]
        for r in range(n):  # (L v)[r] = Σ_k L[r, k] v[k] (L is zero above its diagonal)
            row = L[r]
            acc = 0.0
            for k in range(n):
                acc += row[k] * vt[k]
            wt[r] = acc
        for _pass in range(2):
            for b in range(t):
                wb = W[b]
                acc = 0.0
                for k in range(n):
                    acc += wt[k] * wb[k]
                for k in range(n):
                    wt[k] -= acc * wb[k]
            acc = 0.0
            for k in range(n):
                acc += wt[k] * wt[k]
            inv = 1.0 / np.sqrt(acc)
            for k in range(n):
                wt[k] *= inv
    for a in range(n):
        out = JshT[o + a]
        ja = qidx[o + a]
        for k in range(n):
            out[k] = 0.0
        out[ja] = 1.0
        for t in range(nl):
            wt = W[t]
            coef = wt[ja]
            for k in range(n):
                out[k] -= coef * wt[k]
        for j in range(d):
            aj = act[o + j]
            if aj >= 1.0:
                continue
            uj = UT[o + j]
            coef = (1.0 - aj) * uj[o + a]
            for k in range(n):
                out[k] -= coef * uj[o + qinv[o + k]]


@jit
def _zero_rows(J, o, m) -> bool:
    """Whether rows o:o+m of J are all zero."""
    n = J.shape[1]
    for a in range(o, o + m):
        for k in range(n):
            if J[a, k] != 0.0:
                return False
    return True


@jit
def _level_of(off, a) -> int:
    """The level whose block holds stacked row a."""
    i = 0
    while off[i + 1] <= a:
        i += 1
    return i


@jit
def decompose(w, mode, extrapolate=False):
    r"""Per-level weighted SVD (8), activation (17) and shaped J̄ᵢ, J̄ᵢ^#, Nᵢ (18a)–(18b).

    Reads M, J, off, delta, width, identity of the workspace ``w``; writes L, LinvT, JshT, UT, sig, act,
    VT, rank (see the module docstring), Rwarm: the left singular vectors of this call (one per row),
    the warm start of the next (the rotations left to do are then small; identity blocks are a valid cold start), and
    warm. ``identity``: per level, whether Jᵢ = Π, a permutation of I (a posture task over all joints,
    row a on joint qidx[a], qinv the inverse); only affects speed: with Pᵢ₋₁ an exact projector, such a
    level's J̄ᵢ^# = Πᵀ Uᵢ A Uᵢᵀ (below).

    A level decomposed in a basis of range(Pᵢ₋₁) is warm-started in one of two ways (``warm``): if
    Pᵢ₋₁ is a projector of the same rank as at the last call, the basis is that call's Vᵢ projected
    and re-orthonormalized (no range_basis, and the rows are nearly orthogonal already) — with
    ``extrapolate`` (this call is the next of a sequence of control steps), extrapolated from the
    calls before, and kept for the next; otherwise, if
    range_basis takes the same pivot rows as at the last call (so its basis moved continuously), the
    Jacobi rotations start from that call's R. Either way the same range and matrix, so the same SVD up
    to the signs the rotations settle on, with fewer sweeps.
    """
    M, J, off, delta, width, identity, qidx, qinv = w.M, w.J, w.off, w.delta, w.width, w.identity, w.qidx, w.qinv
    kind = w.kind
    L, LinvT, JshT, UT, VT, sig, act, rank = w.L, w.LinvT, w.JshT, w.UT, w.VT, w.sig, w.act, w.rank
    Rwarm, warm, pivots, dims, Jh0, P, live = w.Rwarm, w.warm, w.pivots, w.dims, w.Jh0, w.P, w.live
    VT_hist, hist, order = w.VT_hist, w.hist, w.order
    scn = w.sc_nn
    Z, Ul, Rm, QT, X, S, Lw = scn[0], scn[1], scn[2], scn[3], scn[4], scn[5], scn[6]
    sv, dots = w.sc_n[0], w.sc_m[0]
    piv = w.sc_i
    n = M.shape[0]
    r = off.shape[0] - 1
    msum = off[r]
    cholesky(M, L)
    lower_inverse(L, Lw)
    for a in range(n):
        for c in range(n):
            LinvT[a, c] = Lw[c, a]
    zero_level = w.zero_level
    for i in range(r):
        zero_level[i] = 1 if _zero_rows(J, off[i], off[i + 1] - off[i]) else 0
    # Ĵ⁰ = J L⁻ᵀ: row a is Σ_k J[a, k] (row k of L⁻ᵀ), over the nonzero entries of J (a task moves
    # only the joints that carry its frame; a posture row has a single one); not for a level of zero rows
    for a in range(msum):
        if zero_level[_level_of(off, a)]:
            continue
        out = Jh0[a]
        for c in range(n):
            out[c] = 0.0
        for k in range(n):
            jak = J[a, k]
            if jak == 0.0:
                continue
            row = LinvT[k]  # (zero below the diagonal; full-length loops, see Z below)
            for c in range(n):
                out[c] += jak * row[c]
    for a in range(msum):
        sig[a] = 0.0
        act[a] = 0.0
    nl = 0  # live directions (a > 0) of the levels done so far: rows live[:nl] of VT
    kept = 0  # of which fully active (a = 1)
    projector = True  # every live direction so far has a = 1: Pᵢ₋₁ is an orthogonal projector
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        if zero_level[i]:
            # Jᵢ = 0 (a limit level with no joint in its band): rank 0, J̄ᵢ = 0, J̄ᵢ^# = 0, Nᵢ = Nᵢ₋₁ -- what
            # the SVD below gives, without its O(m n²)
            for a in range(o, o + m):
                for b in range(o, o + m):
                    UT[a, b] = 0.0
                for k in range(n):
                    VT[a, k] = 0.0
                    JshT[a, k] = 0.0
            rank[i] = 0
            warm[i] = 0
            dims[i] = 0
            hist[i] = 0
            continue
        if kind[i] == KIND_JOINT_LIMITS:
            # a joint-limit level: only the joints in their bands have a row (usually one or two of mᵢ)
            d = n
            p = limit_level_svd(J, Jh0, VT, act, live, nl, o, m, piv, X, Rm, sv, dots, UT, sig, RANK_RTOL)
            warm[i] = 0
            dims[i] = 0
            hist[i] = 0
        else:
            large = m > SMALL_LEVEL
            d = n
            seeded = False  # QT from last call's Vᵢ: nearly the right singular vectors already
            warm_R = False  # QT from range_basis with last call's pivots: last call's R is a warm start
            if large:
                if warm[i] & 1 and projector and rank[i] == n - nl and n - nl < m:
                    d = n - nl
                    if dims[i] != d:  # the history holds vectors of another rank: seed from VT
                        hist[i] = 0
                    seeded = _warm_basis(VT, VT_hist, hist[i], extrapolate, o, d, live, nl, QT)
                if not seeded:
                    _form_P(VT, act, live, nl, P, w.Vt)
                if not seeded and kept == 0:
                    # no direction above is fully active (e.g. dls): Pᵢ₋₁ has full rank but for accidents,
                    # so decompose all mᵢ rows (range_basis would return d = n; a direction it would drop,
                    # with a residual < RANGE_ATOL, gives a σ below the rank tolerance here)
                    d = n
                elif not seeded:
                    d = range_basis(P, QT, X, sv, piv)
                    if warm[i] & 2 and d == dims[i] and d < m:
                        warm_R = True
                        for c in range(d):
                            if piv[c] != pivots[i, c]:
                                warm_R = False
                                break
                    for c in range(d):
                        pivots[i, c] = piv[c]
            for a in range(o, o + m):
                for b in range(o, o + m):
                    UT[a, b] = 0.0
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
                else:  # S[c, k] = Qᵀ[c] · P[:, k] = Qᵀ[c] · P[k] (P symmetric): dot products on rows
                    for c in range(d):
                        qc = QT[c]
                        for k in range(n):
                            pk = P[k]
                            acc = 0.0
                            for l in range(n):
                                acc += qc[l] * pk[l]
                            S[c, k] = acc
                if identity[i]:  # Ĵ⁰ᵢ = Π L⁻ᵀ: Xᵀ[c, a] = S[c] · (row qidx[a] of L⁻ᵀ)
                    for c in range(d):
                        Sc = S[c]
                        for a in range(m):
                            row = LinvT[qidx[o + a]]
                            acc = 0.0
                            for k in range(n):
                                acc += Sc[k] * row[k]
                            X[c, a] = acc
                else:
                    for c in range(d):
                        for a in range(m):
                            acc = 0.0
                            for k in range(n):
                                acc += S[c, k] * Jh0[o + a, k]
                            X[c, a] = acc
                if warm_R:  # X ← R₀ᵀ X and R = R₀ (R₀: last call's rotation, in the same basis up to its drift)
                    for c in range(d):
                        for a in range(m):
                            S[c, a] = 0.0
                        for b in range(d):
                            rcb = Rwarm[o + c, o + b]
                            for a in range(m):
                                S[c, a] += rcb * X[b, a]
                        for b in range(d):
                            Rm[c, b] = Rwarm[o + c, o + b]
                    for c in range(d):
                        for a in range(m):
                            X[c, a] = S[c, a]
                # rows nearly orthogonal already (seeded basis or last call's rotation): large pairs first.
                # Seeded: the rows stay unsorted (each near its seed row), kept so for the next prediction.
                svd_rows(X, d, m, Rm, sv, warm_R, COARSE if (seeded or warm_R) else 0.0, not seeded)
                if not seeded:
                    for c in range(d):
                        for b in range(d):
                            Rwarm[o + c, o + b] = Rm[c, b]
                # Vᵢ = Q R (rows in the SVD's order) into the history (or scratch), then sorted into VT
                # (kept unless a seeded call repeats the last one: one that is not seeded starts it anew)
                keep = extrapolate or not seeded or hist[i] == 0
                if keep:
                    for c in range(d):
                        for k in range(n):
                            VT_hist[2, o + c, k] = VT_hist[1, o + c, k]
                            VT_hist[1, o + c, k] = VT_hist[0, o + c, k]
                    hist[i] = min(hist[i] + 1, 3) if seeded else 1
                Vu = VT_hist[0] if keep else S
                for c in range(d):
                    vu = Vu[o + c] if keep else Vu[c]
                    for k in range(n):
                        vu[k] = 0.0
                    for b in range(d):
                        rcb = Rm[c, b]
                        qb = QT[b]
                        for k in range(n):
                            vu[k] += rcb * qb[k]
                for j in range(d):  # descending σ (already so unless seeded)
                    order[j] = j
                if seeded:
                    for j in range(d):
                        best = j
                        for k in range(j + 1, d):
                            if sv[order[k]] > sv[order[best]]:
                                best = k
                        tmp = order[j]
                        order[j] = order[best]
                        order[best] = tmp
                dims[i] = d
                smax = sv[order[0]]
                for j in range(d):
                    c = order[j]
                    if sv[c] <= RANK_RTOL * max(smax, scale) or sv[c] == 0.0:
                        break
                    sig[o + j] = sv[c]
                    inv = 1.0 / sv[c]
                    for a in range(m):
                        UT[o + j, o + a] = X[c, a] * inv
                    vu = Vu[o + c] if keep else Vu[c]
                    for k in range(n):
                        VT[o + j, k] = vu[k]
                    p += 1
                warm[i] = 1 if seeded else 3
            else:
                # X = Ĵᵢ = Ĵ⁰ᵢ Pᵢ₋₁ (m × n); its SVD by rows, Rᵀ Ĵᵢ = Σ Vᵀ, gives Uᵢ = R.
                if large:  # P formed: X[a] = Σ_k Ĵ⁰[a, k] P[k] (P symmetric)
                    for a in range(m):
                        for c in range(n):
                            X[a, c] = 0.0
                        for k in range(n):
                            jak = Jh0[o + a, k]
                            if jak == 0.0:  # (a posture row of Ĵ⁰ = L⁻ᵀ is zero left of its diagonal)
                                continue
                            for c in range(n):
                                X[a, c] += jak * P[k, c]
                else:  # X[a] = Ĵ⁰[a] − Σₜ aₜ (Ĵ⁰[a] · vₜ) vₜ
                    for a in range(m):
                        for c in range(n):
                            X[a, c] = Jh0[o + a, c]
                        for t in range(nl):
                            row = live[t]
                            acc = 0.0
                            for k in range(n):
                                acc += Jh0[o + a, k] * VT[row, k]
                            dots[t] = acc * act[row]
                        for t in range(nl):
                            row = live[t]
                            coef = dots[t]
                            for c in range(n):
                                X[a, c] -= coef * VT[row, c]
                # warm start from last call's rotation R₀: X ← R₀ᵀ X, then U = R₀ G
                if dims[i] != 0:  # last call was in a basis of range(Pᵢ₋₁): its R is no m × m rotation
                    for a in range(m):
                        for b in range(m):
                            Rwarm[o + a, o + b] = 1.0 if a == b else 0.0
                for a in range(m):
                    for c in range(n):
                        S[a, c] = 0.0
                    for b in range(m):
                        rba = Rwarm[o + a, o + b]
                        for c in range(n):
                            S[a, c] += rba * X[b, c]
                    for b in range(m):
                        Rm[a, b] = Rwarm[o + a, o + b]
                for a in range(m):
                    for c in range(n):
                        X[a, c] = S[a, c]
                svd_rows(X, m, n, Rm, sv, True)
                for a in range(m):
                    for j in range(m):
                        Rwarm[o + a, o + j] = Rm[a, j]
                for j in range(m):
                    if sv[j] <= RANK_RTOL * max(sv[0], scale) or sv[j] == 0.0:
                        break
                    sig[o + j] = sv[j]
                    inv = 1.0 / sv[j]
                    for a in range(m):
                        UT[o + j, o + a] = Rm[j, a]
                    for k in range(n):
                        VT[o + j, k] = X[j, k] * inv
                    p += 1
                warm[i] = 0
                dims[i] = 0
                hist[i] = 0
        for j in range(p, m):
            for k in range(n):
                VT[o + j, k] = 0.0
        rank[i] = p
        for j in range(p):
            act[o + j] = activation(sig[o + j], delta[i], width[i], mode)
        # Shaped J̄ᵢ^# = L⁻ᵀ (Vᵢ AΣ⁻¹ Uᵢᵀ) (18a), over directions with a > 0 (J̄ᵢ = Uᵢ AΣ Vᵢᵀ Lᵀ is
        # only ever applied in factored form): Z = L⁻ᵀ Vₗ (the live directions, one contiguous row each)
        # and Uₗ AΣ⁻¹, then (J̄ᵢ^#)ᵀ = Σₜ (aₜ/σₜ) uₜ zₜᵀ, a rank-na update of contiguous rows of JshT
        if identity[i] and projector and d < m and p == d and 2 * nl < d:
            # Jᵢ = I, Pᵢ₋₁ a projector and Uᵢ of full rank d: J̄ᵢ^# = Uᵢ A Uᵢᵀ, and Uᵢ Uᵢᵀ is the orthogonal
            # projector onto L⁻ᵀ range(Pᵢ₋₁) = the q̇ that leave every fully active direction above at
            # rest, {x : (L vₜ)ᵀ x = 0}. With fewer such directions than columns of Uᵢ (fingers: 9 vs 40)
            # J̄ᵢ^# = I − W Wᵀ − Σⱼ (1 − aⱼ) uⱼ uⱼᵀ, W an orthonormal basis of {L vₜ}: n² (nl + fading)
            # products instead of n² d.
            _complement_jsharp(L, VT, live, nl, UT, act, o, d, qidx, qinv, Z, JshT)
            na = -1
        else:
            na = 0
        for j in range(p if na == 0 else 0):
            aj = act[o + j]
            if aj <= 0.0:
                continue
            coef = aj / sig[o + j]
            for a in range(m):
                Ul[na, a] = coef * UT[o + j, o + a]
            if identity[i] and projector and d < m:
                # Jᵢ = Π and Pᵢ₋₁ a projector: Xᵀ = Qᵀ L⁻¹ Πᵀ, so L⁻ᵀ Vᵢ = L⁻ᵀ Q R = Πᵀ Uᵢ Σᵢ (no product)
                for k in range(n):
                    Z[na, k] = sig[o + j] * UT[o + j, o + qinv[o + k]]
            else:
                vj = VT[o + j]
                for rr in range(n):  # (L⁻ᵀ v)[rr] = Σ_k L⁻ᵀ[rr, k] v[k] (full rows, zero below the
                    row = LinvT[rr]  # diagonal: fixed-length loops are faster than the triangle's)
                    acc = 0.0
                    for k in range(n):
                        acc += row[k] * vj[k]
                    Z[na, rr] = acc
            na += 1
        for a in range(m if na >= 0 else 0):
            for k in range(n):
                JshT[o + a, k] = 0.0
            for t in range(na):
                ua = Ul[t, a]
                for k in range(n):
                    JshT[o + a, k] += ua * Z[t, k]
        # (18b): Pᵢ = Pᵢ₋₁ − Vᵢ Aᵢ Vᵢᵀ, kept factored (an orthogonal projector while every a is 0 or 1)
        for j in range(p):
            aj = act[o + j]
            if aj == 0.0:
                continue
            if aj < 1.0:
                projector = False
            else:
                kept += 1
            live[nl] = o + j
            nl += 1
