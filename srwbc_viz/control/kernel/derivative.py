r"""μ of (12b) needs d/dt J̄^#: a backward difference of the shaped J̄^#, rate-limited (Remark 2).

The paper recommends "advanced filtering techniques for μ"; here, as in its Section V, a high-pass rate
limiter: an SVD discontinuity at a rank change (a jump of J̄^#) cannot kick μ by more than the limit.
"""

from __future__ import annotations

from srwbc_viz.control.kernel.jit import jit

__all__ = ["differentiate_jsharp"]


@jit
def differentiate_jsharp(w, dt, rate_limit, has_history):
    r"""Numerical d/dt J̄^# with a slew-rate limiter (Remark 2).

    Jsh_dot ← Jsh_dot + clip((Jsh − Jsh_prev)/dt − Jsh_dot, ±rate_limit·dt), entry by entry: a jump
    of J̄^# (an SVD discontinuity at a rank change) cannot kick μ by more than rate_limit·dt per
    step. Without history (first step, after a reset) the derivative is zero. Jsh_prev ← Jsh.
    """
    Jsh, Jsh_prev, Jsh_dot = w.Jsh, w.Jsh_prev, w.Jsh_dot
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
