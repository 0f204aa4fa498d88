"""The controller in a plain MuJoCo loop of your own: Panda's hand draws a circle, 1 kHz, no srwbc_viz.sim.

What it shows: `srwbc_viz.control` is a library. You build a Pinocchio model, a list of tasks (a joint-limit
level, the hand's position and orientation, a posture) and a `Controller`; each millisecond you read q, q̇ from
your simulator, give the hand's reference (x_des, ẋ_des, ẍ_des) and write back the torques τ the controller
returns. Here the simulator is MuJoCo, loaded from Panda's URDF of example-robot-data (the URDF's visuals and
collision meshes are dropped: MuJoCo reads neither `package://` paths nor `.dae` files, and the dynamics need
only the inertias); τ goes in as MuJoCo's applied generalized force.

Run it (example-robot-data installed: `pip install example-robot-data`, part of the test extra)::

    python examples/panda_mujoco_loop.py            # 4 s: one circle of 5 cm radius in 4 s
    python examples/panda_mujoco_loop.py --quick    # 1 s (CI)

It prints the hand's tracking error (RMS and largest after the first 0.2 s, final) in millimetres and the
largest |τ|/effort; with ``--json FILE`` it writes them there too.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio

from srwbc_viz.control import Controller, ControllerParams, JointLimitTask, PostureTask, RotationTask, TranslationTask

HOME = {"panda_joint2": -0.785398, "panda_joint4": -2.35619, "panda_joint6": 1.5707, "panda_joint7": 0.785398}
RADIUS, PERIOD = 0.05, 4.0  # the circle the hand draws [m], [s]


def panda_urdf() -> Path:
    """Panda's URDF in example-robot-data (installed as a Python package)."""
    for entry in sys.path:
        urdf = Path(entry) / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
        if urdf.is_file():
            return urdf
    raise SystemExit("example-robot-data is not installed: pip install example-robot-data")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=PERIOD, help="simulated seconds (default: one circle)")
    parser.add_argument("--quick", action="store_true", help="1 s only (for CI)")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    duration = 1.0 if args.quick else args.duration

    # One model for both: the URDF without its meshes (inertias, joints and limits are all the dynamics need).
    xml = re.sub(r"<(visual|collision)\b.*?</\1>", "", panda_urdf().read_text(), flags=re.S)
    mj_model = mujoco.MjModel.from_xml_string(xml)
    mj_model.opt.timestep = 0.001
    mj_data = mujoco.MjData(mj_model)
    model = pinocchio.buildModelFromXML(xml)
    names = [model.names[j] for j in range(1, model.njoints)]
    assert names == [mj_model.joint(i).name for i in range(mj_model.njnt)], "joint orders differ"
    model.armature[:] = mj_model.dof_armature[:] = 0.1  # rotor inertia [kg m²]: the same in both

    tasks = [
        JointLimitTask("limits", stiffness=2000.0, damping=80.0, n_joints=model.nv, band_ratio=0.05),
        TranslationTask("hand", frame="panda_hand", stiffness=1000.0, damping=60.0, max_reflected_inertia=25.0),
        RotationTask("hand_rot", frame="panda_hand", stiffness=100.0, damping=20.0, max_reflected_inertia=1.0),
        PostureTask("posture", stiffness=20.0, damping=5.0, max_reflected_inertia=10.0, n_joints=model.nv),
    ]
    ctrl = Controller(model, tasks, ControllerParams(transition="smooth", torque_limits=True))

    q = pinocchio.neutral(model)
    for joint, value in HOME.items():
        q[model.joints[model.getJointId(joint)].idx_q] = value
    mj_data.qpos[:] = q
    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, q)
    centre = data.oMf[model.getFrameId("panda_hand")].translation.copy()
    centre[1] -= RADIUS  # the circle starts where the hand is, in the y-z plane

    w = 2 * np.pi / PERIOD
    errors, effort = [], 0.0
    steps = round(duration / mj_model.opt.timestep)
    for k in range(steps):
        t = k * mj_model.opt.timestep
        c, s = np.cos(w * t), np.sin(w * t)
        ctrl.set_reference(
            "hand",
            position=centre + RADIUS * np.array([0.0, c, s]),
            velocity=RADIUS * w * np.array([0.0, -s, c]),
            acceleration=-RADIUS * w * w * np.array([0.0, c, s]),
        )
        tau, _diag = ctrl.step(mj_data.qpos.copy(), mj_data.qvel.copy(), t)
        mj_data.qfrc_applied[:] = tau
        mujoco.mj_step(mj_model, mj_data)
        effort = max(effort, float(np.max(np.abs(tau) / np.maximum(model.effortLimit, 1e-9))))
        if t >= 0.2:
            pinocchio.framesForwardKinematics(model, data, mj_data.qpos)
            target = centre + RADIUS * np.array([0.0, np.cos(w * (t + 0.001)), np.sin(w * (t + 0.001))])
            errors.append(np.linalg.norm(data.oMf[model.getFrameId("panda_hand")].translation - target))

    err = np.array(errors) * 1000.0
    result = {
        "duration_s": duration,
        "steps": steps,
        "hand_error_rms_mm": round(float(np.sqrt(np.mean(err**2))), 3),
        "hand_error_max_mm": round(float(err.max()), 3),
        "hand_error_final_mm": round(float(err[-1]), 3),
        "max_effort_ratio": round(effort, 3),
    }
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
