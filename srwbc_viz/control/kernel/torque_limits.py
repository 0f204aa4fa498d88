r"""Torque limits that keep priority: the levels of (21) given up from the lowest, in closed form.

The law (21) is a sum of per-level torques, τ = g + Σᵢ τᵢ with τᵢ = J̄ᵢᵀ Fᵢ (Fᵢ as the kernel keeps it:
Fᵢ,ctrl of (23a) plus row i of (μ − μ̄)v, the part of τ_μ that acts on level i's own row of (12a)).
Scaling level i's torque by sᵢ ∈ [0, 1] changes nothing in the rows of the other levels: with the
block-diagonal J̄ J̄^# (Section II-D), J̄ⱼ^#ᵀ J̄ᵢᵀ = 0 for j ≠ i, so a level above a scaled one keeps its
closed loop (29). τ is affine in each sᵢ, so the largest sᵢ that fits the efforts e is a minimum of ratios:

    τ(s) = b + s c,  |τₖ| ≤ eₖ  ⇔  s ≤ (sign(cₖ) eₖ − bₖ)/cₖ  for every k with cₖ ≠ 0  (given |b| ≤ e)

with b = g + Σⱼ<ᵢ τⱼ (the levels above at full strength, those below at 0) and c = τᵢ. The lowest level
is scaled first; only when sᵣ = 0 is not enough (b itself exceeds) is level r − 1 scaled, and so on. The
``kept`` top levels are never scaled (the first, and every limit level at the top: their rows hold the joints
off their stops and the links apart, so they get the effort first); if g + Σ_{i<kept} τᵢ alone exceeds, τ is
clipped to the efforts (saturation, reported).
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.control.kernel.jit import jit

__all__ = ["limit_torque"]


@jit
def _demand(tau, effort):
    """max over limited joints of |τₖ|/eₖ (0 if none is limited)."""
    out = 0.0
    for k in range(tau.shape[0]):
        e = effort[k]
        if e < np.inf:
            ratio = abs(tau[k]) / e
            if ratio > out:
                out = ratio
    return out


@jit
def _largest_scale(base, c, effort):
    r"""Largest s ∈ [0, 1] with |base + s c| ≤ effort, or −1 if ``base`` itself exceeds it."""
    s = 1.0
    for k in range(base.shape[0]):
        e = effort[k]
        if e == np.inf:
            continue
        b = base[k]
        if abs(b) > e:
            return -1.0
        ck = c[k]
        if ck > 0.0:
            bound = (e - b) / ck
        elif ck < 0.0:
            bound = (-e - b) / ck
        else:
            continue
        if bound < s:
            s = bound
    return max(s, 0.0)


@jit
def limit_torque(g, tau_lvl, r, kept, effort, scale, tau, base, report):
    r"""τ = g + Σᵢ sᵢ τᵢ within the efforts, the lowest levels given up first (module docstring).

    Args:
        g: Gravity torque (n,). tau_lvl: Per-level torques τᵢ = J̄ᵢᵀ Fᵢ (r, n). r: Number of levels.
        kept: The top levels never scaled (≥ 1).
        effort: Per-joint |τ| limit (n,) [N m or N]; inf: unlimited.
        scale: Out (r,): the factors sᵢ (1: kept, 0: given up).
        tau: Out (n,): the limited torque.
        base: Scratch (n,).
        report: Out (2,): [number of joints clipped (0 unless the kept levels alone exceed), the
            hierarchy's demand max |τₖ,unlimited|/eₖ].
    """
    n = g.shape[0]
    for k in range(n):
        s = g[k]
        for i in range(r):
            s += tau_lvl[i, k]
        tau[k] = s
    for i in range(r):
        scale[i] = 1.0
    report[0] = 0.0
    report[1] = _demand(tau, effort)
    if report[1] <= 1.0:
        return
    for i in range(r - 1, kept - 1, -1):
        for k in range(n):  # b = g + Σⱼ<ᵢ τⱼ (summed afresh: no cancellation from the full sum)
            s = g[k]
            for j in range(i):
                s += tau_lvl[j, k]
            base[k] = s
        si = _largest_scale(base, tau_lvl[i], effort)
        if si >= 0.0:
            scale[i] = si
            for k in range(n):
                v = base[k] + si * tau_lvl[i, k]
                e = effort[k]  # |v| ≤ e up to the ratio's rounding: clamp that last bit
                tau[k] = min(max(v, -e), e)
            return
        scale[i] = 0.0
    clipped = 0
    for k in range(n):  # the kept levels alone exceed: saturate
        v = g[k]
        for j in range(kept):
            v += tau_lvl[j, k]
        e = effort[k]
        if abs(v) > e:
            clipped += 1
            v = min(max(v, -e), e)
        tau[k] = v
    report[0] = clipped
