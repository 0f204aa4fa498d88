r"""The paper's claims, judged from the experiments' logs with the analysis' own functions (:mod:`srwbc_viz.analysis`:
``singular_mask``, ``sim1_metrics``, ``impedance_response``, ``contact_metrics``, ``task_metrics``).

A claim is a dict: ``name``, ``experiment``, ``task``, ``sensing``, ``measured``, ``comparison`` (``≥`` or ``≤``),
``threshold``, ``unit``, ``passed`` and ``detail`` (what the number is). A claim that cannot be judged (the
stretch never became singular, a robot with one end-effector has no other to disturb) is a :class:`~.plan.Skip`.

Stretch (per end-effector, each mode's run evaluated in the *smooth* run's singular intervals of the stretched
level, as ``compare`` does):

* ``torque_rate_ratio``: max ‖dτ/dt‖ (after the transient) hard / smooth;
* ``tracking_cost``: |smooth − hard| of the stretched task's max error outside the singular intervals [m];
* ``strict_priority``: for the levels above (not the limit levels), in the smooth run, the largest of
  max error inside − max error outside the singular intervals [m or rad].
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.analysis.contact import contact_metrics
from srwbc_viz.analysis.metrics import _kind, singular_mask, task_metrics
from srwbc_viz.analysis.paper import impedance_response, sim1_metrics, sim2_metrics
from srwbc_viz.verify.geometry import RobotFacts
from srwbc_viz.verify.plan import Experiment, Skip

__all__ = ["claim", "contact_claims", "impedance_claims", "paper_claims", "stretch_claims"]


def claim(name, exp: str, task, sensing, measured, comparison, threshold, unit, detail) -> dict:
    ok = bool(np.isfinite(measured)) and (measured >= threshold if comparison == "≥" else measured <= threshold)
    return {
        "name": name,
        "experiment": exp,
        "task": task,
        "sensing": sensing,
        "measured": None if not np.isfinite(measured) else float(measured),
        "comparison": comparison,
        "threshold": float(threshold),
        "unit": unit,
        "passed": ok,
        "detail": detail,
    }


def _names(log) -> list[str]:
    return [str(n) for n in log["task_names"]]


def stretch_claims(task: str, logs: dict, metrics: dict, s, sensing: str) -> tuple[list[dict], list[Skip], dict]:
    """The stretch's claims for one end-effector task; ``logs``/``metrics`` by mode. Returns (claims, skips, the
    numbers the report draws: the mask and each mode's sim1 metrics)."""
    exp = f"stretch {task}"
    smooth = logs["smooth"]
    level = _names(smooth).index(task) + 1
    mask = singular_mask(smooth, (level,))
    if any(metrics[m]["diverged"] for m in logs):
        bad = [m for m in logs if metrics[m]["diverged"]]
        return [], [Skip(f"{exp} [{sensing}]", f"diverged in {', '.join(bad)}: {metrics[bad[0]]['divergence']}")], {}
    if not mask.any():
        tm = task_metrics(smooth)[task]
        limit = 1.0 / float(np.min(smooth[f"delta_{level}"])) ** 2
        return (
            [],
            [
                Skip(
                    f"{exp} [{sensing}]",
                    f"stretch unreachable: no singular interval (largest reflected mass {tm['max_reflected_inertia']} "
                    f"{tm['reflected_inertia_unit']} < its limit {limit:.3g}); the target did not take the frame "
                    "to the boundary of its workspace",
                )
            ],
            {},
        )
    by_mode = {m: sim1_metrics(log, mask) for m, log in logs.items()}
    claims = []
    ratio = by_mode["hard"]["max_tau_rate"] / max(by_mode["smooth"]["max_tau_rate"], 1e-12)
    claims.append(
        claim(
            "smooth activation removes the torque jumps",
            exp,
            task,
            sensing,
            ratio,
            "≥",
            s["torque_rate_ratio"],
            "",
            f"max ‖dτ/dt‖ hard {by_mode['hard']['max_tau_rate']:.1f} / smooth "
            f"{by_mode['smooth']['max_tau_rate']:.1f} N m/s (dls {by_mode['dls']['max_tau_rate']:.1f}); "
            f"singular {by_mode['smooth']['singular_time_s']} s in {len(by_mode['smooth']['singular_intervals'])} "
            "intervals found from the log",
        )
    )
    out_s = by_mode["smooth"]["max_error_outside_singular"][task]
    out_h = by_mode["hard"]["max_error_outside_singular"][task]
    claims.append(
        claim(
            "no tracking cost outside the singular intervals",
            exp,
            task,
            sensing,
            abs(out_s - out_h) if out_s is not None and out_h is not None else np.nan,
            "≤",
            s["tracking_cost"],
            "m",
            f"max error outside: smooth {out_s} m, hard {out_h} m",
        )
    )
    names = _names(smooth)
    above = [n for i, n in enumerate(names[: level - 1], start=1) if not _kind(smooth, i).zero_reference]
    if above:
        inside = by_mode["smooth"]["max_error_inside_singular"]
        outside = by_mode["smooth"]["max_error_outside_singular"]
        rise = {n: (inside[n] or 0.0) - (outside[n] or 0.0) for n in above}
        worst = max(rise, key=rise.get)
        claims.append(
            claim(
                "strict priority: higher levels unchanged by the singularity",
                exp,
                task,
                sensing,
                rise[worst],
                "≤",
                s["priority_tolerance"],
                "m or rad",
                f"largest rise of a higher level's max error inside vs outside: {worst} "
                f"({inside[worst]} vs {outside[worst]}); levels above: {', '.join(above)}",
            )
        )
        skips = []
    else:
        skips = [Skip(f"strict priority of {task} [{sensing}]", "no task level above it")]
    return claims, skips, {"mask": mask, "by_mode": by_mode}


def impedance_claims(exp: Experiment, log, metrics: dict, facts: RobotFacts, s, sensing: str):
    """The push's and the twist's claims (see :mod:`.plan` for the experiment)."""
    name = exp.name
    if metrics["diverged"]:
        return [], [Skip(f"{name} [{sensing}]", f"diverged: {metrics['divergence']}")], {}
    names = _names(log)
    level = exp.info["level"]
    others = [
        i
        for i, n in enumerate(names, start=1)
        if facts.task_kinds[i - 1] in ("translation", "rotation")
        and n not in (exp.task, next(e.orientation_task for e in facts.end_effectors if e.position_task == exp.task))
    ]
    r = impedance_response(log, level, others)
    claims = [
        claim(
            "desired impedance: steady displacement vs F/K",
            name,
            exp.task,
            sensing,
            r["relative_deviation"],
            "≤",
            s["impedance_error"],
            "",
            f"{1e3 * r['displacement_m']:.2f} mm vs F/K {1e3 * r['expected_F_over_K_m']:.2f} mm under "
            f"{r['force_N']} N (window {r['window_s']} s)",
        )
    ]
    skips: list[Skip] = []
    for kind, key, unit in (("translation", "undisturbed_position", "m"), ("rotation", "undisturbed_rotation", "rad")):
        mine = {names[j - 1]: r["others_max_error"][j] for j in others if facts.task_kinds[j - 1] == kind}
        if mine:
            worst = max(mine, key=mine.get)
            claims.append(
                claim(
                    f"the other end-effectors undisturbed ({kind})",
                    name,
                    exp.task,
                    sensing,
                    mine[worst],
                    "≤",
                    s[key],
                    unit,
                    "max ‖x̃‖ under the push: " + ", ".join(f"{n} {v}" for n, v in mine.items()),
                )
            )
        elif not skips:
            skips.append(Skip(f"decoupling of {exp.task} [{sensing}]", "no other end-effector to disturb"))
    numbers = {"push": r}
    twist = exp.info.get("twist")
    if twist is not None:
        ee = next(e for e in facts.end_effectors if e.position_task == exp.task)
        j = names.index(ee.orientation_task) + 1
        t = log["t"]
        angle = _kind(log, j).error_norm(log[f"err_{j}"])
        under = (t >= twist[0]) & (t <= twist[1])
        before = float(angle[np.searchsorted(t, twist[0]) - 1])
        peak = float(angle[under].max()) if under.any() else np.nan
        end = float(angle[-1])
        expected = exp.info["expected_angle"]
        claims.append(
            claim(
                "a disabled level's frame compliant through null-space compliance (30)",
                name,
                ee.orientation_task,
                sensing,
                peak - before,
                "≥",
                0.5 * expected,
                "rad",
                f"rotation under {exp.info['torque']} N m with {ee.orientation_task} disabled: {before:.4f} → max "
                f"{peak:.4f} rad (threshold: half of τ/k_posture = {expected:.3f} rad)",
            )
        )
        claims.append(
            claim(
                "… and back after the torque's removal",
                name,
                ee.orientation_task,
                sensing,
                end - before,
                "≤",
                s["twist_return"],
                "rad",
                f"angle {end:.4f} rad at the end, {t[-1] - twist[1]:.2f} s after the removal (before: {before:.4f})",
            )
        )
        numbers["twist"] = {"before": before, "peak": peak, "end": end}
    return claims, skips, numbers


def contact_claims(exp: Experiment, log, metrics: dict, facts: RobotFacts, s, sensing: str):
    """The table's claims: force vs K·depth, the other end-effectors (and the platform) undisturbed."""
    if metrics["diverged"]:
        return [], [Skip(f"{exp.name} [{sensing}]", f"diverged: {metrics['divergence']}")], {}
    others = tuple(e.position_task for e in facts.end_effectors if e.position_task != exp.task)
    others += tuple(n for n, k in zip(facts.task_names, facts.task_kinds, strict=True) if k == "platform_pose")
    m = contact_metrics(log, exp.task, others, tuple(exp.info["window"]))
    if m["contact_time"] == 0.0:
        return [], [Skip(f"{exp.name} [{sensing}]", "the frame never touched the table")], m
    steady = (log["t"] >= exp.info["window"][0]) & (log["t"] <= exp.info["window"][1])
    force = np.linalg.norm(np.asarray(log["contact_wrench"])[steady][:, :, :3].mean(axis=0), axis=1)
    touching = [str(n) for n, f in zip(log["contact_links"], force, strict=True) if f > 0.5]
    claims = [
        claim(
            "contact: force = K·depth",
            exp.name,
            exp.task,
            sensing,
            m["force_error"],
            "≤",
            s["contact_error"],
            "",
            f"f_n {m['steady_normal_force']:.2f} N vs K_n·depth {m['impedance_force']:.2f} N "
            f"(depth {1e3 * m['depth']:.1f} mm); p99 force rate {m['force_rate_p99']:.0f} N/s; touching: "
            f"{', '.join(touching) or 'none'} (a contact on a link other than the one carrying {exp.info['frame']} "
            "is not collocated to the task)",
        )
    ]
    if m["max_disturbance"]:
        worst = max(m["max_disturbance"], key=m["max_disturbance"].get)
        claims.append(
            claim(
                "contact: the others undisturbed",
                exp.name,
                exp.task,
                sensing,
                m["max_disturbance"][worst],
                "≤",
                s["undisturbed_position"],
                "m",
                "max ‖x̃‖ over the run: " + ", ".join(f"{k} {v:.2e}" for k, v in m["max_disturbance"].items()),
            )
        )
    return claims, [], m


def _tcp(m1: dict) -> list[str]:
    return [n for n in m1["smooth"]["max_error_outside_singular"] if n.endswith("tcp_position")]


def _tracking_cost(m1: dict) -> float:
    out_s, out_h = m1["smooth"]["max_error_outside_singular"], m1["hard"]["max_error_outside_singular"]
    return max(abs(out_s[n] - out_h[n]) for n in _tcp(m1))


#: Section V's figures as docs/paper.md publishes them (ideal sensing; tests/test_verify.py checks they are the
#: page's): the figures ``verify`` reproduces on the paper's robot, (what, unit, value).
README_SECTION_V = {
    "sim1 smooth max ‖dτ/dt‖": ("N m/s", 449.0),
    "sim1 hard max ‖dτ/dt‖": ("N m/s", 7137.0),
    "sim1 dls max ‖dτ/dt‖": ("N m/s", 122.0),
    "sim1 smooth p99 ‖dτ/dt‖": ("N m/s", 198.0),
    "sim1 singular time": ("s", 6.39),
    "sim2 phase 1 left TCP displacement": ("m", 0.0985),
    "sim2 phase 2 right TCP displacement x": ("m", 0.1),
    "sim2 phase 2 right TCP displacement z": ("m", 0.1),
}


def paper_claims(logs: dict, metrics: dict, s, sensing: str) -> tuple[list[dict], dict]:
    """The shipped sim1 (three modes, in the smooth run's singular intervals) and sim2: the paper's claims, and
    (ideal sensing) README's Section V figures within 5 %. ``logs``: by "smooth"/"hard"/"dls"/"sim2"."""
    mask = singular_mask(logs["smooth"])
    m1 = {mode: sim1_metrics(logs[mode], mask) for mode in ("smooth", "hard", "dls")}
    m2 = sim2_metrics(logs["sim2"])
    ratio = m1["hard"]["max_tau_rate"] / m1["smooth"]["max_tau_rate"]
    claims = [
        claim("smooth activation removes the torque jumps", "paper sim1", None, sensing, ratio, "≥",
              s["torque_rate_ratio"], "", f"hard {m1['hard']['max_tau_rate']} / smooth {m1['smooth']['max_tau_rate']}"),
        claim("no tracking cost outside the singular intervals", "paper sim1", None, sensing,
              _tracking_cost(m1), "≤", s["tracking_cost"], "m",
              "largest |smooth − hard| of a TCP translation's max error outside: "
              + ", ".join(f"{n} {m1['smooth']['max_error_outside_singular'][n]} vs "
                          f"{m1['hard']['max_error_outside_singular'][n]}" for n in _tcp(m1))),
        claim("desired impedance: steady displacement vs F/K", "paper sim2", "left_tcp_position", sensing,
              m2["phase1"]["relative_deviation"], "≤", s["impedance_error"], "",
              f"{m2['phase1']['left_tcp_displacement_m']} m vs {m2['phase1']['expected_F_over_K_m']} m"),
        claim("the other end-effectors undisturbed (translation)", "paper sim2", "left_tcp_position", sensing,
              m2["phase1"]["right_tcp_max_deviation_m"], "≤", s["undisturbed_position"], "m", "right TCP"),
        claim("the other end-effectors undisturbed (rotation)", "paper sim2", "left_tcp_position", sensing,
              m2["phase1"]["right_tcp_max_rotation_rad"], "≤", s["undisturbed_rotation"], "rad", "right TCP"),
    ]  # fmt: skip
    measured = {
        "sim1 smooth max ‖dτ/dt‖": m1["smooth"]["max_tau_rate"],
        "sim1 hard max ‖dτ/dt‖": m1["hard"]["max_tau_rate"],
        "sim1 dls max ‖dτ/dt‖": m1["dls"]["max_tau_rate"],
        "sim1 smooth p99 ‖dτ/dt‖": m1["smooth"]["p99_tau_rate"],
        "sim1 singular time": m1["smooth"]["singular_time_s"],
        "sim2 phase 1 left TCP displacement": abs(m2["phase1"]["left_tcp_displacement_m"]),
        "sim2 phase 2 right TCP displacement x": abs(m2["phase2_right_tcp"]["displacement_m"][0]),
        "sim2 phase 2 right TCP displacement z": abs(m2["phase2_right_tcp"]["displacement_m"][2]),
    }
    if sensing == "ideal":
        for what, (unit, readme) in README_SECTION_V.items():
            claims.append(
                claim(f"README Section V: {what} within 5 %", "paper", None, sensing,
                      abs(measured[what] - readme) / readme, "≤", 0.05, "",
                      f"measured {measured[what]:.4g} {unit}, README {readme:g} {unit}")
            )  # fmt: skip
    return claims, {"sim1": m1, "sim2": m2, "measured": measured}
