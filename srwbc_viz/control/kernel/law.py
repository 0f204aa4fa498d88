r"""The control law (21) with the task-level laws (23a)–(23e), the reference acceleration (24), the
null-space compliance (30), and B·y by forward substitution (Section IV-A).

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

import numpy as np

from srwbc_viz.control.kernel.jit import jit

__all__ = ["apply_B", "control_law", "forward_dynamics"]

# Coefficient kinds of level operators Uᵢ diag(c) Uᵢᵀ.
_LAMBDA, _LAMBDA_PINV, _PROJ, _GAMMA = 0, 1, 2, 3


@jit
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


@jit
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


@jit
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


@jit
def _rows_combination(AT, o, m, y, out):
    """out = Σₐ y[o + a] AT[o + a, :] (= A[:, o:o+m] y[o:o+m] for AT = Aᵀ), along contiguous rows."""
    n = AT.shape[1]
    for k in range(n):
        out[k] = 0.0
    for a in range(m):
        ya = y[o + a]
        for k in range(n):
            out[k] += ya * AT[o + a, k]


@jit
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


@jit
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


@jit
def apply_B(J, Jsh, off, y, z):
    r"""z = B y with B = T⁻¹ of (19), by forward substitution (no matrix is formed or inverted).

    T is unit lower block-triangular with blocks Jᵢ J̄ⱼ^#, so T z = y gives
    zᵢ = yᵢ − Jᵢ Σ_{j<i} J̄ⱼ^# zⱼ (the recursion in the proof of Proposition 1). Algorithm 1 forms
    the same B explicitly (``srwbc_viz.control.transform.algorithm1``); the control law only ever
    needs B times a vector.
    """
    _apply_BT(J, Jsh.T.copy(), off, y, z)


@jit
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


@jit
def control_law(w, dq, nsc):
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
    otherwise it is taken from ``w.fext`` as given.

    Reads the decomposition, the task rows and references, K̄, D̄ and Pinocchio's terms from the
    workspace ``w``; writes τ to ``w.tau`` (n,), Fᵢ,ctrl + ((μ − μ̄)v)ᵢ to ``w.F`` (Σm,) and ẋ − ẋ_des
    to ``w.xdt``.
    """
    M, C, g, J, Jdot, off, L, V = w.M, w.C, w.g, w.J, w.Jdot, w.off, w.L, w.V
    Jsh, Jsh_dot, Ublk, sig, act, xerr = w.Jsh, w.Jsh_dot, w.Ublk, w.sig, w.act, w.xerr
    xd_des, xdd_des, Kbar, Dbar, ff_on, dyn_on = w.xd_des, w.xdd_des, w.Kbar, w.Dbar, w.ff_on, w.dyn_on
    tau, F, xdt, fext, tau_ext = w.tau, w.F, w.xdt, w.fext, w.tau_ext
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


@jit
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
