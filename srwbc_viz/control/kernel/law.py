r"""The control law (21) with the task-level laws (23a)–(23e), the reference acceleration (24), the
null-space compliance (30), and B·y by forward substitution (Section IV-A); with torque limits on,
the sum (21) level by level (:mod:`~srwbc_viz.control.kernel.torque_limits`).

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
from srwbc_viz.control.kernel.torque_limits import limit_torque

__all__ = ["apply_B", "apply_BT", "control_law", "forward_dynamics"]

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

    UT: Uᵀ in the level blocks (row o + j is uⱼ, contiguous)."""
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
def _mat2_vec2(C, M, x1, y1, x2, y2, out1, out2):
    r"""out1 = C x1 + M y1 and out2 = C x2 + M y2 in one pass over C and M (as _mat2_vec)."""
    n = M.shape[0]
    for k in range(n):
        out1[k] = 0.0
        out2[k] = 0.0
    for c in range(n):
        x1c, y1c, x2c, y2c = x1[c], y1[c], x2[c], y2[c]
        for k in range(n):
            ckc = C[k, c]
            mck = M[c, k]
            out1[k] += ckc * x1c + mck * y1c
            out2[k] += ckc * x2c + mck * y2c


@jit
def _rows_dot(AT, o, m, x, out):
    """out[o + a] = AT[o + a, :] · x for a < m (= Aᵀ x over a level's columns of A)."""
    n = AT.shape[1]
    for a in range(m):
        s = 0.0
        for k in range(n):
            s += AT[o + a, k] * x[k]
        out[o + a] = s


@jit
def _gain_apply(UT, sig, act, o, m, Kbar, diagonal, y, out, t1):
    """out[o:o+m] = Kᵢ y with Kᵢ = ΛᵢΛᵢ^# K̄ᵢ ΛᵢΛᵢ^# (gains projected onto controllable directions);
    ``diagonal``: K̄ᵢ is diagonal (an m-long product instead of m²)."""
    _level_apply(UT, sig, act, o, m, _PROJ, y, t1)
    if diagonal:
        for a in range(m):
            out[o + a] = Kbar[o + a, o + a] * t1[o + a]
    else:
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
    needs B times a vector. Jsh: J̄^# (n, Σm).
    """
    apply_BT(J, Jsh.T.copy(), off, y, z, np.empty(J.shape[1]))


@jit
def _apply_BT2(J, JT, off, y1, z1, y2, z2, acc1, acc2):
    """z1 = B y1 and z2 = B y2 as in apply_BT, in one pass over J and J̄^#ᵀ."""
    n = J.shape[1]
    r = off.shape[0] - 1
    for k in range(n):
        acc1[k] = 0.0
        acc2[k] = 0.0
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        for a in range(m):
            s1 = y1[o + a]
            s2 = y2[o + a]
            for k in range(n):
                jak = J[o + a, k]
                s1 -= jak * acc1[k]
                s2 -= jak * acc2[k]
            z1[o + a] = s1
            z2[o + a] = s2
        if i == r - 1:
            break
        for a in range(m):
            za1 = z1[o + a]
            za2 = z2[o + a]
            for k in range(n):
                jt = JT[o + a, k]
                acc1[k] += jt * za1
                acc2[k] += jt * za2


@jit
def apply_BT(J, JT, off, y, z, acc):
    """z = B y as in apply_B, with JT = J̄^#ᵀ (Σm, n) (contiguous rows); acc: scratch (n,)."""
    n = J.shape[1]
    r = off.shape[0] - 1
    for k in range(n):
        acc[k] = 0.0
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        for a in range(m):
            s = y[o + a]
            for k in range(n):
                s -= J[o + a, k] * acc[k]
            z[o + a] = s
        if i == r - 1:
            break  # the last level's J̄^# z is not needed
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

    With ``w.limits_on``, τ is kept within ``w.effort`` by scaling the per-level torques J̄ᵢᵀFᵢ, the lowest
    levels first (``kernel.torque_limits``; factors in ``w.tau_scale``, the parts in ``w.tau_lvl``).

    If ``nsc``, the last level's external force is (30): F^extᵣ = τ^ext − Σᵢ<ᵣ Jᵢᵀ ΛᵢΛᵢ^# F^extᵢ;
    otherwise it is taken from ``w.fext`` as given.

    Reads the decomposition, the task rows and references, K̄, D̄ and Pinocchio's terms from the
    workspace ``w``; writes τ to ``w.tau`` (n,), Fᵢ,ctrl + ((μ − μ̄)v)ᵢ to ``w.F`` (Σm,) and ẋ − ẋ_des
    to ``w.xdt``.
    """
    M, C, g, J, Jdot, off, L = w.M, w.C, w.g, w.J, w.Jdot, w.off, w.L
    JT, JdT, UT, sig, act, xerr = w.JshT, w.Jsh_dotT, w.UT, w.sig, w.act, w.xerr
    xd_des, xdd_des, Kbar, Dbar, ff_on, dyn_on = w.xd_des, w.xdd_des, w.Kbar, w.Dbar, w.ff_on, w.dyn_on
    tau, F, xdt, fext, tau_ext, diag_gains = w.tau, w.F, w.xdt, w.fext, w.tau_ext, w.diag_gains
    n = M.shape[0]
    r = off.shape[0] - 1
    msum = off[r]
    sn, sm = w.sc_n, w.sc_m
    t1, t2, t3, t4, t5, t6, w_acc, wd_acc = sn[0], sn[1], sn[2], sn[3], sn[4], sn[5], sn[6], sn[7]
    wv = t1
    tm, tm2, fx, xdot, v, Tdv, BTdv, kx = sm[0], sm[1], sm[2], sm[3], sm[4], sm[5], sm[6], sm[7]
    dx, xdd_ref, B_ref, mu_v, lam_arg, mu_arg = sm[8], sm[9], sm[10], sm[11], sm[12], sm[13]
    # Without external forces every F^ext and τ^ext term is zero (and so is (30)): skip them.
    forces = False
    for a in range(msum):
        fx[a] = fext[a]
        if fext[a] != 0.0:
            forces = True
    for k in range(n):
        if tau_ext[k] != 0.0:
            forces = True
    if nsc and forces:
        # in the posture's coordinates: coordinate qinv[o + k] is joint k (its joints in any order)
        o = off[r - 1]
        qinv = w.qinv
        for k in range(n):
            fx[o + qinv[o + k]] = tau_ext[k]
        for i in range(r - 1):
            oi = off[i]
            mi = off[i + 1] - oi
            _level_apply(UT, sig, act, oi, mi, _GAMMA, fext, tm)  # J̄ᵢJ̄ᵢ^# for ΛᵢΛᵢ^#, see above
            for k in range(n):
                s = 0.0
                for a in range(mi):
                    s += J[oi + a, k] * tm[oi + a]
                fx[o + qinv[o + k]] -= s

    for a in range(msum):
        s = 0.0
        for k in range(n):
            s += J[a, k] * dq[k]
        xdot[a] = s
    for a in range(msum):
        xdt[a] = xdot[a] - xd_des[a]

    # v = B ẋ, with the running sums Σⱼ<ᵢ J̄ⱼ^# vⱼ and Σⱼ<ᵢ d/dt J̄ⱼ^# vⱼ for Ṫ v.
    for k in range(n):
        w_acc[k] = 0.0
        wd_acc[k] = 0.0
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
    # the running sums end as J̄^# v and d/dt J̄^# v: (μ v)ᵢ = J̄ᵢ^#ᵀ (C J̄^# v + M d/dt J̄^# v)

    # Per level: K x̃, D ẋ̃; μᵢ ẋ̃ᵢ for (24); and (μ v)ᵢ + μᵢ(· − vᵢ ...) = J̄ᵢ^#ᵀ(C (J̄^#v + J̄ᵢ^# yᵢ) +
    # M (d/dt J̄^#v + d/dt J̄ᵢ^# yᵢ)) with yᵢ the argument of μᵢ in Fᵢ (the diagonal block μ̄ᵢvᵢ leaves
    # τ_μ); both μ products of a level in one pass over C and M.
    zero_level = w.zero_level
    for a in range(msum):
        xdd_ref[a] = 0.0
    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        if zero_level[i]:  # Jᵢ = 0 (rank 0, a = 0): Kᵢ, Dᵢ, Λᵢ, μᵢ act on nothing; ẍᵢ,ref = ẍᵢ,des
            for a in range(m):
                kx[o + a] = 0.0
                dx[o + a] = 0.0
                mu_v[o + a] = 0.0
                xdd_ref[o + a] = xdd_des[o + a]
            if i == r - 1:
                break
            continue
        for a in range(m):
            ma = -v[o + a]
            if ff_on[i]:
                ma += xd_des[o + a]
            if dyn_on[i] and i > 0:
                ma += v[o + a] - xdot[o + a]
            mu_arg[o + a] = ma
        _gain_apply(UT, sig, act, o, m, Kbar, diag_gains[i], xerr, kx, tm)
        _gain_apply(UT, sig, act, o, m, Dbar, diag_gains[i], xdt, dx, tm)
        _rows_combination(JT, o, m, mu_arg, t3)
        _rows_combination(JdT, o, m, mu_arg, t4)
        for k in range(n):
            t3[k] += w_acc[k]
            t4[k] += wd_acc[k]
        if i == r - 1:
            _mat2_vec(C, M, t3, t4, t5)
            _rows_dot(JT, o, m, t5, mu_v)
            break
        _rows_combination(JT, o, m, xdt, t1)
        _rows_combination(JdT, o, m, xdt, t2)
        _mat2_vec2(C, M, t1, t2, t3, t4, t6, t5)
        _rows_dot(JT, o, m, t6, tm2)
        _rows_dot(JT, o, m, t5, mu_v)
        # ẍ_ref (24)
        for a in range(m):
            tm[o + a] = fx[o + a] - tm2[o + a] - dx[o + a] - kx[o + a]
        _level_apply(UT, sig, act, o, m, _LAMBDA_PINV, tm, xdd_ref)
        for a in range(m):
            xdd_ref[o + a] += xdd_des[o + a]
    # Σⱼ<ᵢ Bᵢⱼ ẍⱼ,ref = (B ẍ_ref)ᵢ − ẍᵢ,ref and (Ḃ ẋ) = −B Ṫ v, in one pass
    _apply_BT2(J, JT, off, xdd_ref, B_ref, Tdv, BTdv, t1, t2)

    for i in range(r):
        o = off[i]
        m = off[i + 1] - o
        if zero_level[i]:  # (every term of Fᵢ is a level operator with a = 0 or J̄ᵢ^#ᵀ = 0)
            for a in range(m):
                F[o + a] = 0.0
            continue
        if ff_on[i] or (dyn_on[i] and i > 0):
            for a in range(m):
                la = 0.0
                if ff_on[i]:
                    la += xdd_des[o + a]
                if dyn_on[i] and i > 0:
                    la += (B_ref[o + a] - xdd_ref[o + a]) - BTdv[o + a]
                lam_arg[o + a] = la
            _level_apply(UT, sig, act, o, m, _LAMBDA, lam_arg, tm)
        else:  # Λᵢ·0 (an impedance-only level)
            for a in range(m):
                tm[o + a] = 0.0
        for a in range(m):
            F[o + a] = tm[o + a] + mu_v[o + a] - kx[o + a] - dx[o + a]
        if forces:
            _level_apply(UT, sig, act, o, m, _GAMMA, fx, lam_arg)
            for a in range(m):
                s = 0.0
                for k in range(n):
                    s += JT[o + a, k] * tau_ext[k]
                F[o + a] += lam_arg[o + a] - s

    if w.limits_on[0]:
        _limited_torque(w, r)
        return
    # τ = g + Σᵢ J̄ᵢᵀ Fᵢ = g + L Σᵢ Vᵢ AΣ Uᵢᵀ Fᵢ
    for k in range(n):
        wv[k] = 0.0
    for i in range(r):
        _add_level_wv(w, i, wv)
    _add_L_times(L, wv, g, tau)


@jit
def _add_level_wv(w, i, wv):
    r"""wv += Vᵢ AΣ Uᵢᵀ Fᵢ, level i's part of L⁻¹τ (J̄ᵢᵀ Fᵢ = L Vᵢ AΣ Uᵢᵀ Fᵢ, from (18a))."""
    VT, UT, sig, act, F, off = w.VT, w.UT, w.sig, w.act, w.F, w.off
    n = VT.shape[1]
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
            wv[k] += VT[o + j, k] * s


@jit
def _add_L_times(L, wv, b, out):
    """out = b + L wv for lower-triangular L."""
    n = L.shape[0]
    for k in range(n):
        s = b[k]
        for c in range(k + 1):
            s += L[k, c] * wv[c]
        out[k] = s


@jit
def _limited_torque(w, r):
    r"""τ of (21) within the efforts: the per-level torques τᵢ = J̄ᵢᵀ Fᵢ = L Vᵢ AΣ Uᵢᵀ Fᵢ into ``w.tau_lvl``,
    then ``torque_limits.limit_torque`` (the lowest levels scaled first, the ``w.tau_kept`` top ones never)."""
    tau_lvl = w.tau_lvl
    n = w.L.shape[0]
    wv, zero = w.sc_n[0], w.sc_n[1]
    for k in range(n):
        zero[k] = 0.0
    for i in range(r):
        if w.zero_level[i]:
            for k in range(n):
                tau_lvl[i, k] = 0.0
            continue
        for k in range(n):
            wv[k] = 0.0
        _add_level_wv(w, i, wv)
        _add_L_times(w.L, wv, zero, tau_lvl[i])
    limit_torque(w.g, tau_lvl, r, w.tau_kept[0], w.effort, w.tau_scale, w.tau, w.sc_n[1], w.tau_report)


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
