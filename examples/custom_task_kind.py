"""A new task kind in one file, used from a controller TOML: ``frame_height``, the height of any frame.

The kind: x = z, the world height of a frame's origin [m], one coordinate. Its Jacobian is the third row of the
frame's LOCAL_WORLD_ALIGNED Jacobian (J = e_zᵀ J_lin, J̇ = e_zᵀ J̇_lin), which the controller's dynamics
already compute for every frame a task names, so the class below only picks the row (``rows = (2,)``) and
says what its coordinate, reference and share of an applied wrench (the force's z) are. Defining the class
registers the kind: from then on a ``[[task]]`` with ``kind = "frame_height"`` is accepted in controller.toml,
the telemetry, log.npz and the GUI carry its level (docs/architecture.md, "Adding a task kind").

What the script does: it writes a controller.toml (the shipped hierarchy with a level ``left_elbow_height`` of
this kind, on ``left_arm_4_link``, before the posture) and a scenario using it, runs the default robot headless,
and 0.1 s in raises the elbow's target by 5 cm (``SetTarget``, the command the GUI's gizmo sends) while both
hands hold their poses; it prints the elbow's height and how far the elbow and the hands are from their targets
at the end. With both hands held the elbow reflects ~114 kg vertically (its level's reflected mass, the paper's
threshold quantity): the level's ``max_reflected_inertia`` is 400 kg, above it, and its gains are sized for it.

Run it::

    python examples/custom_task_kind.py --out runs/custom_task   # 3 s
    python examples/custom_task_kind.py --quick --out /tmp/ct    # 1.5 s (CI)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from srwbc_viz.config import STATIC_CONFIG
from srwbc_viz.control.tasks.frame import FrameTask


class FrameHeightTask(FrameTask):
    """Height of a frame's origin, x = z [m] (world); threshold in kg (the mass reflected vertically)."""

    kind = "frame_height"
    rows = (2,)  # the z row of the frame's 6 × n Jacobian (and of its time derivative)
    threshold_unit = "kg"
    threshold_range = (1.0, 1000.0, 1.0)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return ("z",)

    def current(self, dyn, q):
        return dyn.p[self.slot][2:3].copy()

    def error(self, dyn, q, reference_position, out):
        out[:] = dyn.p[self.slot][2:3] - reference_position

    def reference_from_pose(self, position, rotation):  # a target pose (the GUI's gizmo) → x_des
        return np.asarray(position, dtype=float)[2:3].copy()

    def target_pose(self, reference_position, position, rotation):  # x_des → where the target is drawn
        return np.array([position[0], position[1], float(reference_position[0])]), rotation

    def _collocated(self, dyn, force, torque, point):  # its share of a wrench on the frame's body
        return np.asarray(force, dtype=float)[2:3].copy()


LEVEL = """
[[task]]
name = "left_elbow_height"
kind = "frame_height"           # the kind defined above
frame = "left_arm_4_link"
stiffness = 3000.0              # [N/m]
damping = 800.0                 # [N s/m]: ζ ≈ 0.7 for the ~114 kg the elbow reflects vertically
max_reflected_inertia = 400.0   # [kg] above the ~114 kg (with 25, as the hands have, the level is off)

"""


def write_files(out: Path) -> Path:
    """controller.toml (the shipped one with the new level before the posture) and a scenario using it."""
    out.mkdir(parents=True, exist_ok=True)
    shipped = (STATIC_CONFIG / "controller.toml").read_text()
    head, posture = shipped.split('[[task]]\nname = "posture"')
    (out / "controller.toml").write_text(head + LEVEL.lstrip("\n") + '[[task]]\nname = "posture"' + posture)
    scenario = out / "elbow.toml"
    scenario.write_text(
        "[scenario]\n"
        'name = "elbow"\n'
        'description = "Raise the left elbow 5 cm with both hands held (a frame_height level)."\n'
        "duration = 3.0\n"
        f'robot = "{(STATIC_CONFIG / "robot.toml").as_posix()}"\n'
        'controller = "controller.toml"\n'
    )
    return scenario


def main(argv: list[str] | None = None) -> dict:
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim import commands as C
    from srwbc_viz.sim.engine import Engine

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/custom_task"), help="where the TOML files go")
    parser.add_argument("--quick", action="store_true", help="1.5 s instead of 3 s (for CI)")
    args = parser.parse_args(argv)

    scenario = load_scenario(str(write_files(args.out)))
    engine = Engine(scenario)
    level = engine.controller.index("left_elbow_height")
    elbow = engine.controller.task(level)
    steps = round((1.5 if args.quick else scenario.duration) / engine.dt)
    target = None
    for k in range(steps):
        if k == 100:  # 0.1 s: the elbow's target 5 cm above where it is
            z0 = float(engine.snapshot().anchor_pos[engine.anchors.index("left_arm_4_link")][2])  # [m]
            target = z0 + 0.05
            engine.apply(C.SetTarget("left_elbow_height", (target,)))
        engine.step()
        if engine.diverged:
            raise SystemExit(f"diverged: {engine.diverged}")
    err = engine.last.diagnostics.error
    off = engine.controller.offsets
    names = engine.controller.task_names
    return {
        "kind": type(elbow).__name__ + f" ({elbow.kind})",
        "level": level + 1,
        "elbow_target_m": round(target, 4),
        "elbow_start_m": round(target - 0.05, 4),
        "elbow_height_m": round(float(engine.snapshot().anchor_pos[engine.anchors.index("left_arm_4_link")][2]), 4),
        "elbow_error_mm": round(1000 * abs(float(err[off[level]])), 3),
        "right_hand_error_mm": round(
            1000 * float(np.linalg.norm(err[off[names.index("right_tcp_position")] :][:3])), 3
        ),
        "left_hand_error_mm": round(1000 * float(np.linalg.norm(err[off[names.index("left_tcp_position")] :][:3])), 3),
    }


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
