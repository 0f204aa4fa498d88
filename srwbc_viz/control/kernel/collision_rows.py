r"""The self-collision level's per-step numerics (:mod:`srwbc_viz.control.tasks.self_collision`): which pairs may
be near their band (a joint-space bound), which rows the pairs inside take, and the rows themselves from
Pinocchio's joint Jacobian columns. Compiled; called from the level's Python rows, around coal's distance
queries."""

from __future__ import annotations

import numpy as np

from srwbc_viz.control.kernel.jit import jit

__all__ = ["assign_rows", "collision_rows", "due_pairs"]


@jit
def due_pairs(W, d0, q0, q, radius, out):
    """The pairs whose distance may be ≤ radiusₚ now: d₀ₚ − Σₖ Wₚₖ |qₖ − q₀ₚₖ| ≤ radiusₚ, into ``out``; their count."""
    count = 0
    for p in range(W.shape[0]):
        bound = d0[p]
        if bound > radius[p]:
            moved = 0.0
            for k in range(q.shape[0]):
                moved += W[p, k] * abs(q[k] - q0[p, k])
            bound -= moved
        if bound <= radius[p]:
            out[count] = p
            count += 1
    return count


@jit
def assign_rows(slot, due, d0, band, q0, q):
    """Rows for the pairs inside their band: a pair keeps its row while inside; new pairs take free rows, closest
    first; the measured pairs' q₀ set to q. Returns (pairs with a row, pairs inside left without one)."""
    for p in due:
        q0[p, :] = q
    inside = np.zeros(d0.shape[0], dtype=np.bool_)
    for p in due:
        inside[p] = d0[p] < band[p]
    for k in range(slot.shape[0]):
        if slot[k] >= 0 and not inside[slot[k]]:
            slot[k] = -1
    for k in range(slot.shape[0]):
        if slot[k] >= 0:
            inside[slot[k]] = False  # has its row
    new = np.array([p for p in due if inside[p]], dtype=np.int64)
    new = new[np.argsort(d0[new])]
    placed = 0
    for k in range(slot.shape[0]):
        if placed < new.shape[0] and slot[k] < 0:
            slot[k] = new[placed]
            placed += 1
    rows = 0
    for k in range(slot.shape[0]):
        rows += slot[k] >= 0
    return rows, new.shape[0] - placed


@jit
def collision_rows(Jw, support, column_v, first, second, slot, pa, pb, normal, d0, band, Minv, J, x, weight):
    r"""The rows of the self-collision level from the WORLD joint Jacobians' columns ``Jw`` (6, nₑ) (Pinocchio's
    ``data.J``, a column per joint including mimic joints, whose columns carry their multipliers; column e moves
    the shapes whose ``support`` has e and adds to q̇ coordinate ``column_v[e]``): ∂d/∂q = nᵀ (J_b(p_b) − J_a(p_a))
    with J_x(p) = J_lin − [p]× J_ang, c = 1/sqrt(∂d/∂q M⁻¹ ∂d/∂qᵀ) (``Minv``: its upper triangle is read),
    J = −c ρ ∂d/∂q, x = c X(δ); J is (rows, n)."""
    n = J.shape[1]
    ne = Jw.shape[1]
    grad = np.zeros(n)
    for k in range(slot.shape[0]):
        J[k, :] = 0.0
        x[k] = 0.0
        weight[k] = 0.0
        p = slot[k]
        if p < 0:
            continue
        nx, ny, nz = normal[p, 0], normal[p, 1], normal[p, 2]
        grad[:] = 0.0
        for side in range(2):
            g = first[p] if side == 0 else second[p]
            pt = pa[p] if side == 0 else pb[p]
            sign = -1.0 if side == 0 else 1.0
            # n × p: (n × p)ᵀ J_ang = nᵀ [p]× J_ang
            cx, cy, cz = ny * pt[2] - nz * pt[1], nz * pt[0] - nx * pt[2], nx * pt[1] - ny * pt[0]
            for col in range(ne):
                if support[g, col]:
                    lin = nx * Jw[0, col] + ny * Jw[1, col] + nz * Jw[2, col]
                    ang = cx * Jw[3, col] + cy * Jw[4, col] + cz * Jw[5, col]
                    grad[column_v[col]] += sign * (lin - ang)
        mass = 0.0
        for i in range(n):
            if grad[i] != 0.0:
                for j in range(n):
                    mass += grad[i] * grad[j] * (Minv[i, j] if i <= j else Minv[j, i])
        c = 1.0 / np.sqrt(mass) if mass > 1e-12 else 0.0
        D = band[p]
        depth = D - d0[p]
        rho = min(depth / D, 1.0)
        for col in range(n):
            J[k, col] = -c * rho * grad[col]
        x[k] = c * (depth * depth / (2.0 * D) if depth <= D else D / 2.0 + depth - D)
        weight[k] = rho
