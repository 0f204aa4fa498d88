r"""The robot dynamics (1) of a tree of 1-DOF revolute and prismatic joints, inside the compiled step:
M(q), the Coriolis matrix C(q, q̇) with Ṁ = C + Cᵀ (the Christoffel one, what Pinocchio's
computeCoriolisMatrix gives), g(q), the joints' WORLD Jacobian and its time variation, and the task
frames' placements — the terms :class:`~srwbc_viz.control.dynamics.RobotDynamics` otherwise takes
from Pinocchio, written into the same arrays.

Spatial vectors are (linear, angular), in world axes at the world origin (Pinocchio's WORLD
convention): Sⱼ the motion of joint j per unit q̇ⱼ (a column of the WORLD Jacobian), vⱼ the velocity
of its body, Ṡⱼ = vⱼ × Sⱼ; Iⱼ the body's spatial inertia. With the bodies' Jacobians J_b,

  M = Σ_b J_bᵀ I_b J_b,   C = Σ_b J_bᵀ (I_b J̇_b + B_b J_b),   B = ½ (v ×* I − I v× + (I v) ×̄*),

where (f ×̄*) u = u ×* f: C q̇ = Σ J_bᵀ (I_b J̇_b q̇ + v_b ×* I_b v_b) is the Coriolis/centrifugal
torque, and B + Bᵀ = İ gives Ṁ = C + Cᵀ. Summed over subtrees (composite I^C, B^C), for k an ancestor
of l (or l): M_kl = S_kᵀ I^C_l S_l, C_kl = S_kᵀ (I^C_l Ṡ_l + B^C_l S_l), C_lk = S_lᵀ (I^C_l Ṡ_k + B^C_l S_k).
Gravity: gⱼ = −g₀ᵀ (m_sub vⱼ + ωⱼ × h_sub) with m_sub, h_sub = Σ m c the subtree's mass and first
moment.
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.control.kernel.jit import jit

__all__ = ["rigid_body_terms"]


@jit
def _cross_motion(v, u, out):
    """out = v × u for motion vectors (linear, angular)."""
    out[0] = v[4] * u[2] - v[5] * u[1] + v[1] * u[5] - v[2] * u[4]
    out[1] = v[5] * u[0] - v[3] * u[2] + v[2] * u[3] - v[0] * u[5]
    out[2] = v[3] * u[1] - v[4] * u[0] + v[0] * u[4] - v[1] * u[3]
    out[3] = v[4] * u[5] - v[5] * u[4]
    out[4] = v[5] * u[3] - v[3] * u[5]
    out[5] = v[3] * u[4] - v[4] * u[3]


@jit
def _cross_force(v, f, out):
    """out = v ×* f for a motion v and a force f (linear: force, angular: moment)."""
    out[0] = v[4] * f[2] - v[5] * f[1]
    out[1] = v[5] * f[0] - v[3] * f[2]
    out[2] = v[3] * f[1] - v[4] * f[0]
    out[3] = v[4] * f[5] - v[5] * f[4] + v[1] * f[2] - v[2] * f[1]
    out[4] = v[5] * f[3] - v[3] * f[5] + v[2] * f[0] - v[0] * f[2]
    out[5] = v[3] * f[4] - v[4] * f[3] + v[0] * f[1] - v[1] * f[0]


@jit
def rigid_body_terms(w, q, dq):
    r"""Joint placements (forward kinematics), S, Ṡ (WORLD Jacobian and its time variation), M with the
    armature, C, g and the task frames' placements, at (q, q̇), into ``w.M``, ``w.C``, ``w.g``, ``w.Jw``,
    ``w.dJw``, ``w.T`` (see the module docstring for the formulas)."""
    oMi, par, jq, rev, axis, place = w.oMi, w.j_parent, w.j_q, w.j_revolute, w.j_axis, w.j_place
    mass, com, inertia, armature = w.j_mass, w.j_com, w.j_inertia, w.j_armature
    Jw, dJw, M, C, g, g0 = w.Jw, w.dJw, w.M, w.C, w.g, w.gravity
    T, fpar, fplace = w.T, w.f_parent, w.f_place
    vel, IC, BC, sc = w.j_vel, w.j_IC, w.j_BC, w.j_sc
    n = par.shape[0]
    Rl = np.empty((3, 3))
    pl = np.empty(3)
    S = sc[0]
    dS = sc[1]
    Iv = sc[2]
    t6 = sc[3]
    f = sc[4]
    h6 = sc[5]
    for j in range(n):
        # ---- forward kinematics: T_world_j = T_world_parent · X_j · exp(Sⱼ qⱼ)
        x = q[jq[j]]
        X = place[j]
        ax, ay, az = axis[j, 0], axis[j, 1], axis[j, 2]
        if rev[j]:  # X · [exp([a]× x), 0]: Rodrigues, R = c I + s [a]× + (1 − c) a aᵀ
            c, s = np.cos(x), np.sin(x)
            u = 1.0 - c
            E00, E01, E02 = c + u * ax * ax, u * ax * ay - s * az, u * ax * az + s * ay
            E10, E11, E12 = u * ax * ay + s * az, c + u * ay * ay, u * ay * az - s * ax
            E20, E21, E22 = u * ax * az - s * ay, u * ay * az + s * ax, c + u * az * az
            for a in range(3):
                x0, x1, x2 = X[a, 0], X[a, 1], X[a, 2]
                Rl[a, 0] = x0 * E00 + x1 * E10 + x2 * E20
                Rl[a, 1] = x0 * E01 + x1 * E11 + x2 * E21
                Rl[a, 2] = x0 * E02 + x1 * E12 + x2 * E22
                pl[a] = X[a, 3]
        else:  # X · [I, a x]
            for a in range(3):
                Rl[a, 0], Rl[a, 1], Rl[a, 2] = X[a, 0], X[a, 1], X[a, 2]
                pl[a] = X[a, 3] + (X[a, 0] * ax + X[a, 1] * ay + X[a, 2] * az) * x
        p = par[j]
        out = oMi[j]
        if p < 0:
            for a in range(3):
                for b in range(3):
                    out[a, b] = Rl[a, b]
                out[a, 3] = pl[a]
        else:
            P = oMi[p]
            for a in range(3):
                for b in range(3):
                    out[a, b] = P[a, 0] * Rl[0, b] + P[a, 1] * Rl[1, b] + P[a, 2] * Rl[2, b]
                out[a, 3] = P[a, 0] * pl[0] + P[a, 1] * pl[1] + P[a, 2] * pl[2] + P[a, 3]
        for b in range(3):
            out[3, b] = 0.0
        out[3, 3] = 1.0
        # ---- Sⱼ (world): the axis wₐ = R a through the joint origin o: (o × wₐ, wₐ); prismatic (wₐ, 0)
        wx = out[0, 0] * ax + out[0, 1] * ay + out[0, 2] * az
        wy = out[1, 0] * ax + out[1, 1] * ay + out[1, 2] * az
        wz = out[2, 0] * ax + out[2, 1] * ay + out[2, 2] * az
        k = jq[j]
        if rev[j]:
            ox, oy, oz = out[0, 3], out[1, 3], out[2, 3]
            S[0], S[1], S[2] = oy * wz - oz * wy, oz * wx - ox * wz, ox * wy - oy * wx
            S[3], S[4], S[5] = wx, wy, wz
        else:
            S[0], S[1], S[2] = wx, wy, wz
            S[3], S[4], S[5] = 0.0, 0.0, 0.0
        vj = vel[j]
        for a in range(6):
            vj[a] = (vel[p, a] if p >= 0 else 0.0) + S[a] * dq[k]
            Jw[a, k] = S[a]
        _cross_motion(vj, S, dS)
        for a in range(6):
            dJw[a, k] = dS[a]
        # ---- the body's spatial inertia (world): [[m I, −[h]×], [[h]×, I_c − m [c]×²]], h = m c
        m = mass[j]
        R = out
        cl = com[j]
        cx = R[0, 0] * cl[0] + R[0, 1] * cl[1] + R[0, 2] * cl[2] + R[0, 3]
        cy = R[1, 0] * cl[0] + R[1, 1] * cl[1] + R[1, 2] * cl[2] + R[1, 3]
        cz = R[2, 0] * cl[0] + R[2, 1] * cl[1] + R[2, 2] * cl[2] + R[2, 3]
        hx, hy, hz = m * cx, m * cy, m * cz
        I = IC[j]
        for a in range(6):
            for b in range(6):
                I[a, b] = 0.0
        I[0, 0] = I[1, 1] = I[2, 2] = m
        # −[h]× (upper right) and [h]× (lower left)
        I[0, 4], I[0, 5], I[1, 3], I[1, 5], I[2, 3], I[2, 4] = hz, -hy, -hz, hx, hy, -hx
        I[3, 1], I[3, 2], I[4, 0], I[4, 2], I[5, 0], I[5, 1] = -hz, hy, hz, -hx, -hy, hx
        Ic = inertia[j]
        for a in range(3):  # R I_c Rᵀ − m [c]×² (= R I_c Rᵀ + m (|c|² I − c cᵀ))
            for b in range(3):
                acc = 0.0
                for e in range(3):
                    acc += R[a, e] * (Ic[e, 0] * R[b, 0] + Ic[e, 1] * R[b, 1] + Ic[e, 2] * R[b, 2])
                I[3 + a, 3 + b] = acc
        cc = cx * cx + cy * cy + cz * cz
        cv = (cx, cy, cz)
        for a in range(3):
            for b in range(3):
                I[3 + a, 3 + b] += m * ((cc if a == b else 0.0) - cv[a] * cv[b])
        # ---- B = ½ (v ×* I − I v× + (I v) ×̄*), column by column: B eₑ = ½ (v ×* (I eₑ) − I (v × eₑ) + eₑ ×* (I v)),
        # with v × eₑ a column of [v×] = [[ω×, v_lin×], [0, ω×]] (two or four nonzeros) and eₑ ×* h (h = I v)
        # a column of [[0, −[h_lin]×], [−[h_lin]×, −[h_ang]×]]
        B = BC[j]
        for a in range(6):
            acc = 0.0
            for b in range(6):
                acc += I[a, b] * vj[b]
            Iv[a] = acc
        lx, ly, lz, wx, wy, wz = vj[0], vj[1], vj[2], vj[3], vj[4], vj[5]
        for e in range(6):
            for a in range(6):
                t6[a] = I[a, e]
            _cross_force(vj, t6, f)  # v ×* (I eₑ)
            for a in range(6):
                B[a, e] = f[a]
        for a in range(6):  # − I (v × eₑ)
            Ia = I[a]
            B[a, 0] -= Ia[1] * wz - Ia[2] * wy
            B[a, 1] -= Ia[2] * wx - Ia[0] * wz
            B[a, 2] -= Ia[0] * wy - Ia[1] * wx
            B[a, 3] -= Ia[1] * lz - Ia[2] * ly + Ia[4] * wz - Ia[5] * wy
            B[a, 4] -= Ia[2] * lx - Ia[0] * lz + Ia[5] * wx - Ia[3] * wz
            B[a, 5] -= Ia[0] * ly - Ia[1] * lx + Ia[3] * wy - Ia[4] * wx
        h0, h1, h2, h3, h4, h5 = Iv[0], Iv[1], Iv[2], Iv[3], Iv[4], Iv[5]
        B[4, 0] -= h2
        B[5, 0] += h1
        B[3, 1] += h2
        B[5, 1] -= h0
        B[3, 2] -= h1
        B[4, 2] += h0
        B[1, 3] -= h2
        B[2, 3] += h1
        B[4, 3] -= h5
        B[5, 3] += h4
        B[0, 4] += h2
        B[2, 4] -= h0
        B[3, 4] += h5
        B[5, 4] -= h3
        B[0, 5] -= h1
        B[1, 5] += h0
        B[3, 5] -= h4
        B[4, 5] += h3
        for a in range(6):
            for e in range(6):
                B[a, e] *= 0.5
    # ---- composite inertias I^C and B^C (children come after their parents)
    for j in range(n - 1, -1, -1):
        p = par[j]
        if p >= 0:
            for a in range(6):
                for b in range(6):
                    IC[p, a, b] += IC[j, a, b]
                    BC[p, a, b] += BC[j, a, b]
    # ---- M, C over (ancestor k, joint l), and g
    for l in range(n):
        kl = jq[l]
        Il, Bl = IC[l], BC[l]
        for a in range(6):
            acc_f = 0.0
            acc_g = 0.0
            acc_h = 0.0
            for b in range(6):
                acc_f += Il[a, b] * dJw[b, kl] + Bl[a, b] * Jw[b, kl]
                acc_g += Il[a, b] * Jw[b, kl]
                acc_h += Bl[b, a] * Jw[b, kl]
            f[a] = acc_f  # I^C_l Ṡ_l + B^C_l S_l
            Iv[a] = acc_g  # I^C_l S_l
            h6[a] = acc_h  # B^C_lᵀ S_l
        kk = l
        while kk >= 0:
            ik = jq[kk]
            c_kl = 0.0
            m_kl = 0.0
            for a in range(6):
                c_kl += Jw[a, ik] * f[a]
                m_kl += Jw[a, ik] * Iv[a]
            C[ik, kl] = c_kl
            M[ik, kl] = m_kl
            M[kl, ik] = m_kl
            if kk != l:
                c_lk = 0.0
                for a in range(6):
                    c_lk += Iv[a] * dJw[a, ik] + h6[a] * Jw[a, ik]
                C[kl, ik] = c_lk
            kk = par[kk]
        M[kl, kl] += armature[l]
        # gravity from the subtree's mass and first moment (in I^C: I[0, 0] = m, I[4, 0] = h_z, ...)
        m_sub, hx, hy, hz = Il[0, 0], Il[5, 1], Il[3, 2], Il[4, 0]
        wx, wy, wz = Jw[3, kl], Jw[4, kl], Jw[5, kl]
        gx = m_sub * Jw[0, kl] + wy * hz - wz * hy
        gy = m_sub * Jw[1, kl] + wz * hx - wx * hz
        gz = m_sub * Jw[2, kl] + wx * hy - wy * hx
        g[kl] = -(g0[0] * gx + g0[1] * gy + g0[2] * gz)
    # (entries between joints on different branches are zero: never written, zero since allocated)
    # ---- task frames: T_world_frame = T_world_joint · X_frame
    for fr in range(fpar.shape[0]):
        j = fpar[fr]
        X = fplace[fr]
        out = T[fr]
        if j < 0:
            for a in range(4):
                for b in range(4):
                    out[a, b] = X[a, b]
            continue
        P = oMi[j]
        for a in range(3):
            for b in range(3):
                out[a, b] = P[a, 0] * X[0, b] + P[a, 1] * X[1, b] + P[a, 2] * X[2, b]
            out[a, 3] = P[a, 0] * X[0, 3] + P[a, 1] * X[1, 3] + P[a, 2] * X[2, 3] + P[a, 3]
        for b in range(3):
            out[3, b] = 0.0
        out[3, 3] = 1.0
