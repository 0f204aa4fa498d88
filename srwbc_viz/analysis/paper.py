r"""The numbers of the paper's Section V (Simulations #1 and #2, the transition modes side by side) and the
report of a run: its metrics and figures by scenario. The paper's hierarchy is named here, and only here
(``PAPER_TASKS``): the generic metrics (:mod:`.metrics`) ask each level's task class.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from srwbc_viz.analysis.figures import figure_fig2, figure_fig3, figure_fig4, figure_overview
from srwbc_viz.analysis.metrics import (
    TRANSIENT,
    _intervals,
    _kind,
    _round,
    error_norms,
    singular_mask,
    task_metrics,
)

__all__ = ["PAPER_TASKS", "comparison_metrics", "impedance_response", "report", "sim1_metrics", "sim2_metrics"]

#: The first five levels of the paper's hierarchy (Section V), by name.
PAPER_TASKS = (
    "platform",
    "right_tcp_position",
    "right_tcp_orientation",
    "left_tcp_position",
    "left_tcp_orientation",
)


def sim1_metrics(log, mask: np.ndarray | None = None) -> dict:
    """Simulation #1: smoothness (max and p99 ‖dτ/dt‖) and tracking inside/outside singular intervals
    (``mask``: the singular intervals to use, by default this run's). A run shorter than ``TRANSIENT``
    (one that diverged at once, say) is measured over all its steps, as :func:`task_metrics` does."""
    t = log["t"]
    after = t > TRANSIENT if np.any(t > TRANSIENT) else np.ones(len(t), dtype=bool)
    rate = log["tau_rate"]
    mask = singular_mask(log) if mask is None else mask[: len(t)]
    norms = error_norms(log)
    names = [str(n) for n in log["task_names"]]

    def worst(select: np.ndarray) -> dict:
        return {n: (_round(norms[select, i].max()) if select.any() else None) for i, n in enumerate(names)}

    return {
        "max_tau_rate": _round(rate[after].max(), 1),
        "p99_tau_rate": _round(np.percentile(rate[after], 99), 1),
        "singular_time_s": _round(mask.sum() * (t[1] - t[0]), 3),
        "singular_intervals": [(round(a, 3), round(b, 3)) for a, b in _intervals(mask, t)],
        "max_error_inside_singular": worst(after & mask),
        "max_error_outside_singular": worst(after & ~mask),
    }


def _phase(log, i: int, component: int | None = None) -> np.ndarray:
    f = log[f"fext_{i}"]
    return (np.abs(f).sum(axis=1) > 0) if component is None else (f[:, component] != 0)


def impedance_response(log, level: int, others=()) -> dict:
    r"""A force on level ``level``'s frame (its collocated force ``fext_<level>`` non-zero): the steady
    displacement against F/K and how far the levels ``others`` (1-based) moved meanwhile.

    The steady window is the second half of the force's phase; the displacement is the mean task error
    along the force's largest component there, F/K that component of the mean force over the task's
    stiffness; ``others_max_error`` {level: max ‖x̃‖ over the phase after the transient, in each task's unit}.
    """
    t = log["t"]
    phase = _phase(log, level)
    t0, t1 = t[phase][0], t[phase][-1]
    steady = phase & (t >= t0 + 0.5 * (t1 - t0))
    f = log[f"fext_{level}"][steady].mean(axis=0)
    k = log[f"stiffness_{level}"]
    err = log[f"err_{level}"]
    disp = err[steady].mean(axis=0)
    axis = int(np.argmax(np.abs(f)))
    settled = phase & (t > TRANSIENT)
    return {
        "window_s": [round(float(t[steady][0]), 3), round(float(t1), 3)],
        "axis": axis,
        "force_N": [round(float(v), 2) for v in f],
        "displacement_m": _round(disp[axis]),
        "expected_F_over_K_m": _round(f[axis] / k[axis]),
        "relative_deviation": _round(abs(disp[axis] - f[axis] / k[axis]) / abs(f[axis] / k[axis])),
        "displacement_range_m": [_round(err[steady][:, axis].min()), _round(err[steady][:, axis].max())],
        "others_max_error": {
            j: _round(np.linalg.norm(log[f"err_{j}"][settled], axis=1).max(), 6) if settled.any() else None
            for j in others
        },
    }


def sim2_metrics(log, reference=None) -> dict:
    """Simulation #2: desired impedance (F/K), decoupling of the right TCP, compliance of the disabled
    left hand through null-space compliance. ``reference``: the counterfactual run without the
    torque at the left TCP; the torque's own effect is the rotation between the two left hands."""
    t = log["t"]
    dt = t[1] - t[0]
    names = [str(n) for n in log["task_names"]]
    i_rpos, i_rrot, i_lpos, i_lrot = (
        names.index(n) + 1
        for n in ("right_tcp_position", "right_tcp_orientation", "left_tcp_position", "left_tcp_orientation")
    )
    out: dict = {}
    # Phase 1: force at the left TCP; steady part = second half of the phase.
    p1 = _phase(log, i_lpos)
    if p1.any():
        r = impedance_response(log, i_lpos, (i_rpos, i_rrot))
        out["phase1"] = {
            "window_s": r["window_s"],
            "left_tcp_force_N": r["force_N"],
            "left_tcp_displacement_m": r["displacement_m"],
            "expected_F_over_K_m": r["expected_F_over_K_m"],
            "relative_deviation": r["relative_deviation"],
            "left_tcp_displacement_range_m": r["displacement_range_m"],
            "right_tcp_max_deviation_m": r["others_max_error"][i_rpos],
            "right_tcp_max_rotation_rad": r["others_max_error"][i_rrot],
        }
    # Phase 2: force at the right TCP; steady = its last second.
    p2 = _phase(log, i_rpos)
    if p2.any():
        steady = p2 & (t >= t[p2][-1] - 1.0)
        f = log[f"fext_{i_rpos}"][steady].mean(axis=0)
        k = log[f"stiffness_{i_rpos}"]
        disp = log[f"err_{i_rpos}"][steady].mean(axis=0)
        out["phase2_right_tcp"] = {
            "window_s": [round(float(t[steady][0]), 3), round(float(t[steady][-1]), 3)],
            "force_N": [round(float(v), 2) for v in f],
            "displacement_m": [_round(v) for v in disp],
            "expected_F_over_K_m": [_round(v) for v in f / k],
        }
    # Torque at the disabled left TCP (rotation task disabled): compliant, bounded, returning.
    tq = _phase(log, i_lrot)
    if tq.any():
        angle = np.linalg.norm(log[f"err_{i_lrot}"], axis=1)
        k0, k1 = np.flatnonzero(tq)[[0, -1]]
        enabled = log[f"enabled_{i_lrot}"][tq]
        out["phase2_left_tcp_torque"] = {
            "window_s": [round(float(t[k0]), 3), round(float(t[k1]), 3)],
            "torque_Nm": [round(float(v), 2) for v in log[f"fext_{i_lrot}"][tq].mean(axis=0)],
            "rotation_task_enabled_during_torque": bool(enabled.any()),
            "angle_before_rad": _round(angle[max(k0 - 1, 0)]),
            "angle_max_under_torque_rad": _round(angle[tq].max()),
            "angle_at_end_rad": _round(angle[-1]),
            "settled_for_s": _round((len(t) - 1 - k1) * dt, 3),
        }
        if reference is not None and len(reference["t"]) == len(t):
            effect = _kind(log, i_lrot).error_difference(log[f"err_{i_lrot}"], reference[f"err_{i_lrot}"])
            out["phase2_left_tcp_torque"].update(
                {
                    "torque_effect_max_rad": _round(effect[tq].max()),
                    "torque_effect_median_rad": _round(np.median(effect[tq])),
                    "torque_effect_at_release_rad": _round(effect[k1]),
                    "torque_effect_at_end_rad": _round(effect[-1], 6),
                    "note": "angle between the left hand with and without the torque (counterfactual run); "
                    "the plain angles above also contain the posture's tracking lag of the moving "
                    "arm and the torso displaced by the right-hand force",
                }
            )
    return out


def comparison_metrics(metrics_by_mode: dict[str, dict]) -> dict:
    """Side by side: smoothness and tracking of the transition modes on the same scenario."""
    out = {
        "max_tau_rate": {m: v["max_tau_rate"] for m, v in metrics_by_mode.items()},
        "p99_tau_rate": {m: v["p99_tau_rate"] for m, v in metrics_by_mode.items()},
    }
    if "smooth" in metrics_by_mode and "hard" in metrics_by_mode:
        out["hard_over_smooth_max_tau_rate"] = _round(
            metrics_by_mode["hard"]["max_tau_rate"] / metrics_by_mode["smooth"]["max_tau_rate"], 2
        )
    for key in ("max_error_inside_singular", "max_error_outside_singular"):
        out[key] = {m: v[key] for m, v in metrics_by_mode.items()}
    return out


def report(log, out_dir: str | Path, scenario: str, reference=None, figures: bool = True) -> dict:
    """Write the figures of a run into ``out_dir`` (unless ``figures`` is False) and return its
    scenario-specific metrics (``reference``: the log of its counterfactual run, if the scenario has one)."""
    out = Path(out_dir)
    drawn = []
    if figures:
        figure_overview(log, out / "overview.png")
        drawn.append("overview.png")
    metrics: dict = {"tasks": task_metrics(log)}
    names = [str(n) for n in log["task_names"]]
    # (limit levels such as the self-collision level above the paper's do not make it another hierarchy)
    paper_levels = [n for i, n in enumerate(names, start=1) if not _kind(log, i).zero_reference]
    is_paper_hierarchy = tuple(paper_levels[: len(PAPER_TASKS)]) == PAPER_TASKS
    if scenario == "sim1" or (is_paper_hierarchy and scenario.startswith("sim1")):
        metrics["sim1"] = sim1_metrics(log)
        if figures:
            figure_fig2(log, out / "fig2.png")
            figure_fig3(log, out / "fig3.png")
            drawn += ["fig2.png", "fig3.png"]
    if scenario == "sim2" or (is_paper_hierarchy and scenario.startswith("sim2")):
        metrics["sim2"] = sim2_metrics(log, reference)
        if figures:
            figure_fig4(log, out / "fig4.png", reference)
            drawn.append("fig4.png")
    if scenario == "contact" or scenario.startswith("contact"):  # the interaction claim with real contact
        from srwbc_viz.analysis.contact import contact_metrics, figure_contact

        metrics["contact"] = contact_metrics(log)
        if figures:
            figure_contact({scenario: log}, out / "contact.png")
            drawn.append("contact.png")
    metrics["figures"] = drawn
    return metrics
