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
    (All three are stored transposed, as ``JshT``, ``Jsh_prevT``, ``Jsh_dotT``; the rule is entrywise.)
    """
    Jsh, Jsh_prev, Jsh_dot = w.JshT, w.Jsh_prevT, w.Jsh_dotT
    rows, cols = Jsh.shape
    step = rate_limit * dt
    for i in range(rows):
        cur, prev, rate = Jsh[i], Jsh_prev[i], Jsh_dot[i]
        if has_history:
            for j in range(cols):  # (selects, not branches: the loop vectorizes; NaN passes through)
                change = (cur[j] - prev[j]) / dt - rate[j]
                change = step if change > step else change
                change = -step if change < -step else change
                rate[j] += change
                prev[j] = cur[j]
        else:
            for j in range(cols):
                rate[j] = 0.0
                prev[j] = cur[j]
