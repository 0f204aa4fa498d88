r"""Recordings and headless runs as Rerun files (``.rrd``): ``srwbc-viz export FILE --rerun OUT.rrd`` and
``srwbc-viz run SCENARIO --rerun OUT.rrd``.

What a ``.rrd`` holds, every frame on the timelines ``sim_time`` (the frame's simulated time, a duration) and
``frame`` (its index in the recording):

- ``robot/<link>``: the link's world pose (Pinocchio's forward kinematics of the frame's q); its visuals are
  logged once, static, as meshes in the link frame (``robot/<link>/visual_<k>``, primitives as trimesh's unit
  shapes scaled), so the viewer places them with the pose.
- ``tasks/<anchor>`` and ``targets/<anchor>``: each task anchor and its target as a pose with axes.
- ``wrenches``, ``wrench_torques``: the applied wrenches' forces (``FORCE_SCALE`` m/N) and torques
  (``TORQUE_SCALE`` m/(N m)) as arrows from their points of action, as the GUI draws them;
  ``contacts``: the contact forces on the robot, arrows ending at the contact points (``CONTACT_SCALE`` m/N).
- ``ellipsoids/<level>``: the reflected-mass ellipsoid of each level of three coordinates at an anchor, the
  geometry the GUI draws (:func:`srwbc_viz.viz.ellipsoids.ellipsoid`: axes Uᵢ, semi-axes from 1/σ² on a log
  scale).
- ``plots/<plot>/<series>``: every plotted telemetry quantity (a declaration with ``plot``,
  :mod:`srwbc_viz.sim.quantities`) as a time series, one entity per series (a level, a joint, a link ...);
  its unit in the series' name (``"hand [m]"``) and as the static ``AnyValues`` ``unit``.

rerun-sdk is an optional dependency (the ``rerun`` extra); it is imported when a file is written.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from srwbc_viz.errors import SrwbcError

__all__ = ["TIMELINE", "FrameRecorder", "export_recording", "plotted_series", "require_rerun", "write_rrd"]

TIMELINE = "sim_time"  # the simulated-time timeline [s, as a duration]
FRAME_TIMELINE = "frame"  # the frame's index


def require_rerun():
    try:
        import rerun
    except ImportError:
        raise SrwbcError("--rerun needs rerun-sdk: pip install 'srwbc-viz[rerun]'") from None
    return rerun


class FrameRecorder:
    """Telemetry frames of a headless run, packed as the live loop publishes them: one after the first step and
    one every ``period`` of simulated time (the loop's ``TELEMETRY_PERIOD``, 10 ms). Pass it as ``on_step`` to
    :func:`~srwbc_viz.sim.headless.run_scenario`."""

    def __init__(self, period: float | None = None):
        from srwbc_viz.sim.loop import TELEMETRY_PERIOD

        self.period = TELEMETRY_PERIOD if period is None else float(period)
        self.frames: list[np.ndarray] = []
        self.engine = None
        self._next = -math.inf

    def __call__(self, engine) -> None:
        from srwbc_viz.sim.telemetry import STATUS_RUNNING, TelemetryLayout, pack

        if self.engine is None:
            self.engine, self.layout = engine, TelemetryLayout.of(engine)
        if engine.t + 1e-9 < self._next:
            return
        rec = np.zeros((), dtype=self.layout.dtype())
        pack(rec, engine.snapshot(), STATUS_RUNNING, 1.0, {}, engine=engine)
        self.frames.append(rec)
        self._next = engine.t + self.period

    def array(self) -> np.ndarray:
        return np.array(self.frames, dtype=self.layout.dtype())


def plotted_series(info, layout) -> list[tuple[str, str, str, str, int]]:
    """(field, plot, series name, unit, column) of every plotted quantity of a frame: the series of a
    quantity are its legend's names (levels, joints, links, coordinates), a scalar is one series (column -1)."""
    from srwbc_viz.control import Task
    from srwbc_viz.sim import quantities

    sizes = quantities.sizes_of(layout)
    tasks = [Task.from_spec(spec) for spec in info.tasks]
    out = []
    for q in quantities.quantities():
        if q.plot is None or not q.frame:
            continue
        dims = q.dims(sizes)
        if not dims:
            out.append((q.name, q.plot, q.legend_names(info)[0], q.unit_of(), -1))
            continue
        names = q.legend_names(info)
        for k in range(dims[0]):
            task = tasks[k] if q.shape[0] == "r" and k < len(tasks) else None
            name = names[k] if k < len(names) else f"{q.name} {k + 1}"
            out.append((q.name, q.plot, name, q.unit_of(task) if task is not None else q.unit_of(), k))
    return out


def write_rrd(frames: np.ndarray, info, robot, out: str | Path, name: str = "srwbc-viz") -> Path:
    """Write telemetry ``frames`` of a session (its :class:`~srwbc_viz.sim.telemetry.SessionInfo` and
    :class:`~srwbc_viz.robot.model.RobotModel`) as a Rerun file ``out``. Returns its path."""
    rr = require_rerun()
    if frames is None or len(frames) == 0:
        raise SrwbcError("no frames to write")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id="srwbc-viz", recording_id=None)
    rec.set_log_time_enabled(False)  # one time line: the simulation's (and the frame index), not wall clock
    rec.save(str(out))
    rec.send_recording_name(name)
    t = frames["t"].astype(float)
    indexes = [rr.TimeColumn(TIMELINE, duration=t), rr.TimeColumn(FRAME_TIMELINE, sequence=np.arange(len(t)))]
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _robot(rr, rec, frames, robot, indexes)
    _anchors(rr, rec, frames, info, indexes)
    _arrows(rr, rec, frames, t)
    _ellipsoids(rr, rec, frames, info, indexes)
    _series(rr, rec, frames, info, indexes)
    rec.flush()
    rec.disconnect()
    return out


def _path(rr, *parts: str) -> str:
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


def _robot(rr, rec, frames, robot, indexes) -> None:
    """Each link's visuals once (static meshes in the link frame) and its world pose per frame."""
    import trimesh

    from srwbc_viz.control.dynamics import link_frame

    units = {
        "box": trimesh.creation.box(extents=(1.0, 1.0, 1.0)),
        "cylinder": trimesh.creation.cylinder(radius=1.0, height=1.0, sections=20),
        "sphere": trimesh.creation.icosphere(subdivisions=2, radius=1.0),
    }
    model = robot.pin_model
    data = model.createData()
    links: dict[str, int] = {}
    for k, v in enumerate(robot.visuals()):
        mesh = (v.mesh if v.shape == "mesh" else units[v.shape]).copy()
        mesh.apply_scale(v.scale)
        mesh.apply_transform(v.origin)
        rgba = np.clip(np.round(255 * np.asarray(v.rgba, dtype=float)), 0, 255).astype(np.uint8)
        rec.log(
            _path(rr, "robot", v.link, f"visual_{k}"),
            rr.Mesh3D(
                vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                vertex_normals=np.asarray(mesh.vertex_normals, dtype=np.float32),
                albedo_factor=rgba,
            ),
            static=True,
        )
        links.setdefault(v.link, link_frame(model, v.link))
    pos = {link: np.zeros((len(frames), 3)) for link in links}
    rot = {link: np.zeros((len(frames), 3, 3)) for link in links}
    for j, q in enumerate(frames["q"]):
        pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
        for link, fid in links.items():
            pos[link][j] = data.oMf[fid].translation
            rot[link][j] = data.oMf[fid].rotation
    for link in links:
        rec.send_columns(
            _path(rr, "robot", link),
            indexes=indexes,
            columns=rr.Transform3D.columns(translation=pos[link], mat3x3=rot[link]),
        )


def _anchors(rr, rec, frames, info, indexes) -> None:
    """The task anchors and their targets, as poses with axes."""
    for k, anchor in enumerate(info.anchors):
        for root, field_p, field_r, length in (
            ("tasks", "anchor_pos", "anchor_rot", 0.14),
            ("targets", "target_pos", "target_rot", 0.09),
        ):
            path = _path(rr, root, anchor)
            rec.log(path, rr.TransformAxes3D(length), static=True)
            rec.send_columns(
                path,
                indexes=indexes,
                columns=rr.Transform3D.columns(translation=frames[field_p][:, k], mat3x3=frames[field_r][:, k]),
            )


def _arrows(rr, rec, frames, t) -> None:
    """Applied wrenches' forces and the contact forces, per frame (their number varies)."""
    from srwbc_viz.viz.scene import FORCE_COLOR, FORCE_SCALE, TORQUE_COLOR, TORQUE_SCALE
    from srwbc_viz.viz.world_view import CONTACT_BASE, CONTACT_COLOR, CONTACT_SCALE

    for j, frame in enumerate(frames):
        rec.set_time(TIMELINE, duration=float(t[j]))
        rec.set_time(FRAME_TIMELINE, sequence=j)
        active = np.asarray(frame["wrench_active"], dtype=bool)
        labels = [bytes(x).decode(errors="replace") for x in frame["wrench_id"][active]]
        rec.log(
            "/wrenches",
            rr.Arrows3D(
                origins=frame["wrench_pos"][active],
                vectors=FORCE_SCALE * frame["wrench_force"][active],
                colors=FORCE_COLOR,
                labels=labels,
            ),
        )
        rec.log(  # torques along their axes (right-hand rule), as the GUI draws them
            "/wrench_torques",
            rr.Arrows3D(
                origins=frame["wrench_pos"][active],
                vectors=TORQUE_SCALE * frame["wrench_torque"][active],
                colors=TORQUE_COLOR,
            ),
        )
        count = (
            min(int(frame["contact_count"]), len(frame["contact_points"]))
            if "contact_count" in frames.dtype.names
            else 0
        )
        points, forces = frame["contact_points"][:count], frame["contact_forces"][:count]
        norm = np.linalg.norm(forces, axis=1, keepdims=True)
        keep = norm[:, 0] > 1e-9
        length = (CONTACT_BASE + CONTACT_SCALE * norm[keep]) * forces[keep] / norm[keep]
        rec.log("/contacts", rr.Arrows3D(origins=points[keep] - length, vectors=length, colors=CONTACT_COLOR))


def _ellipsoids(rr, rec, frames, info, indexes) -> None:
    """The reflected-mass ellipsoid of each drawn level (its centre at the anchor, axes Uᵢ)."""
    from srwbc_viz.viz.ellipsoids import drawn_levels, ellipsoid

    for level in drawn_levels(info):
        i, start = level.index, info.offsets[level.index]
        R = np.zeros((len(frames), 3, 3))
        half = np.zeros((len(frames), 3))
        for j, frame in enumerate(frames):
            sigma = frame["sigma"][start : start + 3]
            R[j], half[j] = ellipsoid(frame["dirs"][i], sigma, int(frame["rank"][i]), level.reference)
        path = _path(rr, "ellipsoids", level.name)
        rec.send_columns(
            path,
            indexes=indexes,
            columns=[
                *rr.Transform3D.columns(translation=frames["anchor_pos"][:, level.anchor], mat3x3=R),
                *rr.Ellipsoids3D.columns(half_sizes=half),
            ],
        )
        rec.log(
            path,
            rr.Ellipsoids3D.from_fields(
                fill_mode="MajorWireframe" if level.wire else "Solid", colors=(120, 160, 230, 110)
            ),
            static=True,
        )


def _series(rr, rec, frames, info, indexes) -> None:
    """Every plotted quantity as time series, one entity per series, with its unit."""
    from srwbc_viz.sim.telemetry import TelemetryLayout

    layout = TelemetryLayout(len(info.joints), info.offsets[-1], len(info.tasks), len(info.anchors), len(info.links))
    for field, plot, series, unit, column in plotted_series(info, layout):
        if field not in frames.dtype.names:
            continue
        values = frames[field] if column < 0 else frames[field][:, column]
        path = _path(rr, "plots", plot, series)
        label = f"{series} [{unit}]" if unit else series
        rec.log(path, rr.SeriesLines(names=label), rr.AnyValues(unit=unit, quantity=field), static=True)
        rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def export_recording(recording, out: str | Path) -> Path:
    """A :class:`~srwbc_viz.sim.recording.Recording`'s frames as a Rerun file (its scenario's robot and
    hierarchy as the replay builds them: no rerun of the session is needed). Returns the path."""
    from srwbc_viz.scenario import load_scenario
    from srwbc_viz.sim.engine import Engine
    from srwbc_viz.sim.runner import session_info
    from srwbc_viz.viz.timeline import as_recorded

    if recording.frames is None or len(recording.frames) == 0:
        raise SrwbcError("the recording holds no frames")
    engine = Engine(as_recorded(load_scenario(recording.scenario), recording.layout), sensing=recording.sensing)
    info = session_info(engine, recording.name or recording.scenario, "rerun")
    return write_rrd(recording.frames, info, engine.robot, out, name=recording.name or recording.scenario)
