r"""The interaction claim with real contact (issue 21), from a run's ``log.npz`` alone: a task pressing on an
object renders its impedance, the rest of the robot is undisturbed.

With the task's impedance (23c) and the contact force collocated to it, the closed loop (29) is at rest
K x̃ = F^ext: pressing a target a depth d below the surface, the steady contact force along the surface's
normal n is

  f_n = nᵀ K n · d,   d = nᵀ x̃ (the TCP stays on the surface, the target is below it)

Measured in a steady window (the target held, the transient over): the mean normal force f_n (the robot's
contact force along n, n the mean force's direction), the mean depth d and K_n = nᵀKn from the log's
stiffness; their ratio f_n / (K_n d) is 1 for a rendered impedance. The other TCP and the platform should
not move (max ‖x̃‖ over the run [m]); no divergence (a finite log to the end); no chattering: the p99 over the
contact's samples of |d f_n / dt| [N/s] (a force that alternates between two values every step has a rate of
order f/dt, 10⁴–10⁵ N/s for tens of newtons).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["CONTACT_TASK", "STEADY_WINDOW", "UNDISTURBED_TASKS", "contact_metrics", "figure_contact"]

#: The shipped scenario's pressing task, the tasks that should not move, its steady window [s].
CONTACT_TASK = "right_tcp_position"
UNDISTURBED_TASKS = ("left_tcp_position", "platform")
STEADY_WINDOW = (4.5, 5.5)


def _level(log, task: str) -> int:
    names = [str(n) for n in log["task_names"]]
    if task not in names:
        raise KeyError(f"no task {task!r} in the log; tasks: {', '.join(names)}")
    return names.index(task) + 1


def contact_metrics(
    log,
    task: str = CONTACT_TASK,
    undisturbed: tuple[str, ...] = UNDISTURBED_TASKS,
    window: tuple[float, float] = STEADY_WINDOW,
) -> dict:
    r"""The claim's numbers (see the module): ``steady_normal_force`` [N], ``depth`` [m], ``stiffness_normal``
    [N/m], ``impedance_force`` = K_n d [N], ``force_ratio`` = f_n / (K_n d), ``force_error`` = |ratio − 1|,
    ``max_disturbance`` {task: max ‖x̃‖ [m or rad]} (the platform's x, y only: metres), ``diverged``,
    ``contact_time`` [s], ``force_rate_p99`` [N/s], ``max_contact_force`` [N].

    Args:
        log: A run's log (``log.npz`` as a mapping).
        task: The translation task that presses.
        undisturbed: Tasks whose error should stay as without the contact (their references are fixed).
        window: The steady window [s] (the target held, the transient over).
    """
    t = np.asarray(log["t"])
    i = _level(log, task)
    err = np.asarray(log[f"err_{i}"])
    K = np.asarray(log[f"stiffness_{i}"])
    wrench = np.asarray(log["contact_wrench"])  # (T, b, 6)
    force = wrench[:, :, :3].sum(axis=1)  # the robot's total contact force [N]
    steady = (t >= window[0]) & (t <= window[1])
    if not steady.any():
        raise ValueError(f"the log has no samples in the steady window {window} s (it ends at {t[-1]:.3g} s)")
    mean_force = force[steady].mean(axis=0)
    norm = float(np.linalg.norm(mean_force))
    n = mean_force / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
    f_n = float((force[steady] @ n).mean())
    depth = float((err[steady] @ n).mean())
    k_n = float(n @ (K * n)) if K.ndim == 1 else float(n @ K @ n)
    expected = k_n * depth
    ratio = f_n / expected if expected != 0 else float("nan")
    touching = np.asarray(log["contact_count"]) > 0
    normal = force @ n
    rate = np.abs(np.diff(normal)) / np.diff(t)
    rate = rate[touching[1:] & touching[:-1]]
    disturbance = {}
    for other in undisturbed:
        j = _level(log, other)
        e = np.asarray(log[f"err_{j}"])
        kinds = [str(k) for k in log["task_kinds"]]
        if kinds[j - 1] == "platform_pose":  # x, y [m] (its yaw is an angle)
            e = e[:, :2]
        disturbance[other] = float(np.linalg.norm(e, axis=1).max())
    finite = all(np.all(np.isfinite(np.asarray(log[k]))) for k in ("q", "dq", "tau"))
    return {
        "task": task,
        "window": list(window),
        "normal": n.tolist(),
        "steady_normal_force": f_n,
        "depth": depth,
        "stiffness_normal": k_n,
        "impedance_force": expected,
        "force_ratio": ratio,
        "force_error": abs(ratio - 1.0),
        "max_disturbance": disturbance,
        "diverged": not finite,
        "contact_time": float(touching.sum() * (t[1] - t[0])) if len(t) > 1 else 0.0,
        "force_rate_p99": float(np.percentile(rate, 99)) if len(rate) else 0.0,
        "max_contact_force": float(np.asarray(log["contact_max_force"]).max()),
    }


def figure_contact(
    logs: dict,
    path: str | Path,
    task: str = CONTACT_TASK,
    undisturbed: tuple[str, ...] = UNDISTURBED_TASKS,
    window: tuple[float, float] = STEADY_WINDOW,
    title: str = "The right hand pressed 5 cm into a table (K = 1000 N/m): force = K·depth",
) -> None:
    """The claim's figure: per run (label → log), the normal contact force and K_n × depth over time, the
    other TCP's and the platform's displacement below (``undisturbed``); the steady window shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    styles = ("-", "--", ":")
    for (label, log), style in zip(logs.items(), styles, strict=False):
        m = contact_metrics(log, task, undisturbed, window)
        t = np.asarray(log["t"])
        n = np.asarray(m["normal"])
        i = _level(log, task)
        force = np.asarray(log["contact_wrench"])[:, :, :3].sum(axis=1) @ n
        kd = m["stiffness_normal"] * np.maximum(np.asarray(log[f"err_{i}"]) @ n, 0.0) * (force > 0)
        ax.plot(
            t, force, style, color="tab:red", label=f"{label}: normal contact force ({m['steady_normal_force']:.2f} N)"
        )
        ax.plot(t, kd, style, color="tab:blue", lw=1, label=f"{label}: K·depth ({m['impedance_force']:.2f} N)")
        for other, color in zip(undisturbed, ("tab:green", "tab:purple", "tab:orange", "tab:brown"), strict=False):
            j = _level(log, other)
            e = np.asarray(log[f"err_{j}"])
            e = e[:, :2] if str(log["task_kinds"][j - 1]) == "platform_pose" else e
            ax2.plot(t, 1e3 * np.linalg.norm(e, axis=1), style, color=color, label=f"{label}: {other}")
    for a in (ax, ax2):
        a.axvspan(*window, color="0.9", zorder=0)
        a.grid(alpha=0.3)
    ax.set_ylabel("force [N]")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title)
    ax2.set_ylabel("‖x̃‖ [mm]")
    ax2.set_xlabel("t [s]")
    if undisturbed:  # (a robot with one end-effector and no platform has nothing to draw there)
        ax2.legend(fontsize=7, loc="upper right", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
