r"""``verify``'s report: ``report.md`` (the robot's numbers, every claim with ideal and observer sensing side by
side, what the observer changed and why, what was skipped and why, every choice, the figures) and
``claims.json`` (the same as data).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from srwbc_viz.analysis.metrics import TRANSIENT, error_norms
from srwbc_viz.sim.observer import MomentumObserver

__all__ = ["write_report"]

OBSERVER_GAIN = MomentumObserver.__init__.__defaults__[0]  # K_O [1/s], the engine's observer


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _shade(ax, mask, t) -> None:
    from srwbc_viz.analysis.metrics import _intervals

    for a, b in _intervals(mask, t):
        ax.axvspan(a, b, color="gold", alpha=0.3, lw=0)


def _figure_stretch(task: str, logs: dict, mask, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for mode, log in logs.items():
        t = log["t"]
        level = [str(n) for n in log["task_names"]].index(task)
        after = t > TRANSIENT
        ax.plot(t[after], log["tau_rate"][after], lw=0.8, label=mode)
        ax2.plot(t, 1e3 * error_norms(log)[:, level], lw=0.8, label=mode)
    t = logs["smooth"]["t"]
    for a in (ax, ax2):
        _shade(a, mask, t)
        a.grid(alpha=0.3)
    ax.set_yscale("log")
    ax.set_ylabel("‖dτ/dt‖ [N m/s]")
    ax.legend(fontsize=8)
    ax.set_title(f"{task} through its straightened arm (yellow: singular, found in the smooth run)")
    ax2.set_ylabel(f"{task} ‖x̃‖ [mm]")
    ax2.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _figure_impedance(exp, logs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    level, axis = exp.info["level"], exp.info["axis"]
    for (sense, log), style in zip(logs.items(), ("-", "--"), strict=False):
        t = log["t"]
        k = log[f"stiffness_{level}"][axis]
        ax.plot(t, 1e3 * log[f"err_{level}"][:, axis], style, color="tab:red", label=f"{sense}: displacement")
        ax.plot(t, 1e3 * log[f"fext_{level}"][:, axis] / k, style, color="tab:blue", lw=0.8, label=f"{sense}: F/K")
        names = [str(n) for n in log["task_names"]]
        norms = error_norms(log)
        for j, n in enumerate(names):
            kind = str(log["task_kinds"][j])
            if kind in ("translation", "rotation") and n != exp.task:
                ax2.plot(t, 1e3 * norms[:, j], style, lw=0.8, label=f"{sense}: {n}")
    ax.set_ylabel(f"x̃ along {'xyz'[axis]} [mm]")
    ax.legend(fontsize=7)
    ax.set_title(f"{exp.task}: a push (F = K d), then its orientation level disabled and twisted")
    ax2.set_ylabel("‖x̃‖ [mm or mrad]")
    ax2.set_xlabel("t [s]")
    ax2.legend(fontsize=6, ncol=2)
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _sensing_notes(claims: list[dict]) -> list[str]:
    """Where a claim holds ideally and fails with the observer: by how much, and why."""
    by = {}
    for c in claims:
        by.setdefault((c["name"], c["experiment"], c["task"]), {})[c["sensing"]] = c
    notes = []
    for (name, exp, _task), pair in by.items():
        ideal, obs = pair.get("ideal"), pair.get("observer")
        if ideal and obs and ideal["passed"] and not obs["passed"]:
            notes.append(
                f"- **{name}** ({exp}): ideal {_fmt(ideal['measured'])}, observer {_fmt(obs['measured'])} against "
                f"{obs['comparison']} {_fmt(obs['threshold'])} {obs['unit']}. The momentum observer's τ^ext is a "
                f"first-order low-pass of the true one (gain K_O = {OBSERVER_GAIN:g} 1/s, bandwidth "
                f"{OBSERVER_GAIN / (2 * np.pi):.0f} Hz, time constant {1e3 / OBSERVER_GAIN:.0f} ms) and it also sees "
                "the model's errors (friction, the controller's torque limits, the armature) as external torque: "
                "what the decoupling compensates is late and not only the wrench."
            )
    return notes


def write_report(
    out: Path, facts, settings, experiments, skips, claims, numbers, logs, results, robot_numbers, sensings
) -> dict:
    """Write ``report.md``, its figures and ``claims.json`` into ``out``; return claims.json's content."""
    out.mkdir(parents=True, exist_ok=True)
    figures: list[tuple[str, str]] = []
    for ee in facts.end_effectors:
        key = (f"stretch {ee.position_task}", sensings[0])
        if numbers.get(key):
            runs = {e.transition: logs[(e.name, sensings[0])] for e in experiments if e.kind == "stretch"
                    and e.task == ee.position_task}  # fmt: skip
            name = f"stretch_{ee.position_task}.png"
            _figure_stretch(ee.position_task, runs, numbers[key]["mask"], out / name)
            figures.append((name, f"{ee.position_task}: ‖dτ/dt‖ and tracking in the three modes ({sensings[0]})"))
    for exp in experiments:
        got = {s: logs[(exp.name, s)] for s in sensings if logs.get((exp.name, s)) is not None}
        got = {s: log for s, log in got.items() if not results[(exp.name, s)]["diverged"]}
        if not got:
            continue
        if exp.kind == "impedance":
            _figure_impedance(exp, got, out / "impedance.png")
            figures.append(("impedance.png", exp.name))
        elif exp.kind == "contact" and any(numbers.get((exp.name, s)) for s in got):
            from srwbc_viz.analysis.contact import figure_contact

            others = tuple(e.position_task for e in facts.end_effectors if e.position_task != exp.task)
            others += tuple(n for n, k in zip(facts.task_names, facts.task_kinds, strict=True) if k == "platform_pose")
            title = f"{exp.task} pressed into a table: force = K·depth"
            figure_contact(got, out / "contact.png", exp.task, others, tuple(exp.info["window"]), title)
            figures.append(("contact.png", exp.name))
    data = {
        "robot": robot_numbers,
        "sensing": list(sensings),
        "passed": all(c["passed"] for c in claims) and bool(claims),
        "claims": claims,
        "skipped": [{"what": s.what, "reason": s.reason} for s in skips],
        "choices": [
            {"name": c.name, "value": c.value, "unit": c.unit, "source": c.source, "meaning": c.meaning}
            for c in settings.choices
        ],
        "end_effectors": [
            {
                "task": e.position_task,
                "frame": e.frame,
                "chain": list(e.chain),
                "reach_m": round(e.reach, 4),
                "home_distance_m": round(e.home_distance, 4),
                "direction": [round(v, 4) for v in e.direction],
                "boundary_m": round(e.boundary, 4),
                "sigma_ratio_at_boundary": round(e.sigma_ratio, 4),
                "limited_by": list(e.limited_by),
                "stretch_direction": e.direction_label,
                "stretch_u": [round(v, 4) for v in e.direction],
                "reflected_mass_stretched": round(e.stretched_mass, 3),
                "reflected_mass_limit": round(e.mass_limit, 3),
                "stretch_candidates": list(e.candidates),
            }
            for e in facts.end_effectors
        ],
        "experiments": [
            {"name": e.name, "kind": e.kind, "scenario": str(e.scenario), "task": e.task, "transition": e.transition}
            for e in experiments
        ],
        "figures": [f for f, _ in figures],
    }
    (out / "claims.json").write_text(json.dumps(data, indent=2, default=_json) + "\n")
    (out / "report.md").write_text(_markdown(facts, data, claims, figures, sensings))
    return data


def _json(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return list(v)
    raise TypeError(type(v))


def _markdown(facts, data, claims, figures, sensings) -> str:
    r = data["robot"]
    live = r["live_loop"]
    rt = live.get("realtime_factor", live.get("skipped", "–"))
    lines = [
        f"# Does the method hold on {facts.name}? (`srwbc-viz verify`)",
        "",
        f"**{'all claims hold' if data['passed'] else 'not every claim holds'}** "
        f"({sum(c['passed'] for c in claims)} of {len(claims)} passed; sensing: {', '.join(sensings)}).",
        "",
        "## The robot",
        "",
        "| n | mass [kg] | controller step, median [µs] | headless speed-up | live loop realtime factor |",
        "|---:|---:|---:|---:|---:|",
        f"| {r['n']} | {r['mass_kg']} | {_fmt(r['step_median_us'])} | {_fmt(r['headless_speedup'])} | {_fmt(rt)} |",
        "",
        "Hierarchy (top first): " + ", ".join(f"{n} ({k})" for n, k in zip(facts.task_names, facts.task_kinds,
                                                                                strict=True)),
        "",
        "| end-effector | frame | chain (root first) | reach ℓ [m] | at home d₀ [m] | stretch u | boundary along u "
        "d* [m] | σ_min/σ_max there | joints at a limit there | reflected mass there / limit [kg] |",
        "|---|---|---|---:|---:|---|---:|---:|---|---:|",
    ]  # fmt: skip
    for e in data["end_effectors"]:
        lines.append(
            f"| {e['task']} | {e['frame']} | {', '.join(e['chain'])} | {e['reach_m']} | {e['home_distance_m']} | "
            f"{e['stretch_direction']} | {e['boundary_m']} | {e['sigma_ratio_at_boundary']} | "
            f"{', '.join(e['limited_by']) or '–'} | "
            f"{e['reflected_mass_stretched']:.3g} / {e['reflected_mass_limit']:.3g} |"
        )
    lines += [
        "",
        "Stretch directions tried (the arm straightened along each; chosen: the nearest singular one with no "
        "limit level acting):",
        "",
    ]
    for e in data["end_effectors"]:
        tried = "; ".join(
            f"{c['direction']}: {c['travel_rad']} rad, {c['reflected_mass']:.3g} kg"
            + (f", {', '.join(c['limit_levels_acting'])} acting" if c["limit_levels_acting"] else "")
            for c in e["stretch_candidates"]
        )
        lines.append(f"- {e['task']} → **{e['stretch_direction']}**. {tried}")
    lines += ["", "## Claims", "", "| claim | experiment | threshold | " + " | ".join(sensings) + " | what |"]
    lines.append("|---|---|---|" + "---:|" * len(sensings) + "---|")
    rows: dict = {}
    for c in claims:
        rows.setdefault((c["name"], c["experiment"]), {})[c["sensing"]] = c
    for (name, exp), by in rows.items():
        first = next(iter(by.values()))
        cells = []
        for s in sensings:
            c = by.get(s)
            cells.append("–" if c is None else f"{_fmt(c['measured'])} {'✅' if c['passed'] else '❌'}")
        lines.append(
            f"| {name} | {exp} | {first['comparison']} {_fmt(first['threshold'])} {first['unit']} | "
            + " | ".join(cells)
            + f" | {first['detail']} |"
        )
    notes = _sensing_notes(claims)
    if notes:
        lines += ["", "### Where the observer changes the verdict", "", *notes]
    lines += ["", "## Skipped", ""]
    lines += [f"- {s['what']}: {s['reason']}" for s in data["skipped"]] or ["- nothing"]
    lines += ["", "## Choices", "", "| setting | value | unit | from | meaning |", "|---|---|---|---|---|"]
    for c in data["choices"]:
        lines.append(f"| {c['name']} | {c['value']} | {c['unit']} | {c['source']} | {c['meaning']} |")
    lines += ["", "## Experiments", ""]
    lines += [f"- {e['name']}: `{e['scenario']}`" for e in data["experiments"]]
    lines += ["", "## Figures", ""]
    lines += [f"![{caption}]({name})\n" for name, caption in figures]
    return "\n".join(lines) + "\n"
