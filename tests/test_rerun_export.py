"""`srwbc-viz export FILE --rerun OUT.rrd` and `srwbc-viz run SCENARIO --rerun OUT.rrd`: the file read back with
Rerun's own reader (rerun.chunk.RrdReader) holds the robot's links posed every frame, both TCP frames and their
targets, every level's activation series and ‖dτ/dt‖ with their units, one row per frame of the recording."""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

from srwbc_viz.cli import main
from srwbc_viz.scenario import load_scenario
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.headless import run_scenario
from srwbc_viz.sim.recording import Recording
from srwbc_viz.sim.runner import session_info

if os.environ.get("SRWBC_REQUIRE_EXTRAS") == "1" and importlib.util.find_spec("rerun") is None:
    raise RuntimeError('tests/test_rerun_export.py needs rerun-sdk (pip install -e ".[test]" or ".[rerun]")')
rr_chunk = pytest.importorskip("rerun.chunk", reason="rerun-sdk (the rerun extra) is not installed")

from srwbc_viz.analysis.rerun_export import FrameRecorder  # noqa: E402


def _read(path) -> dict[str, list]:
    """Entity path → its chunks' record batches (static and temporal)."""
    out: dict[str, list] = {}
    for chunk in rr_chunk.RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def _column(batches, name) -> list:
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def _times(batches) -> list:
    return [v for b in batches if "frame" in b.schema.names for v in b.column("frame").to_pylist()]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """0.4 s of sim1 packed as the live loop publishes frames (every 10 ms), saved as a recording."""
    frames = FrameRecorder()
    push = [(100, C.ApplyWrench("push", "right_tcp", (0.0, 0.0, 30.0)))]  # 30 N up from 0.1 s
    run_scenario(load_scenario("sim1"), None, progress=False, figures=False, steps=400, commands=push, on_step=frames)
    info = session_info(frames.engine, "sim1", "test")
    recording = Recording("sim1", "ideal", frames.layout, 0.001, 400, [], frames.array(), {}, "sim1")
    path = recording.save(tmp_path_factory.mktemp("rec") / "sim1")
    return Recording.load(path), info, frames.engine


def test_export_rerun_writes_the_robot_tasks_and_series_of_every_frame(recorded, tmp_path):
    recording, info, engine = recorded
    out = tmp_path / "sim1.rrd"
    recording_path = recording.save(tmp_path / "r")
    assert main(["export", str(recording_path), "--rerun", str(out)]) == 0
    entities = _read(out)
    n = len(recording.frames)
    assert n == 40

    links = sorted({v.link for v in engine.robot.visuals()})
    assert len(links) >= 15
    for link in links:
        batches = entities[f"/robot/{link}"]
        assert _times(batches) == list(range(n)), link
        assert any(k.startswith(f"/robot/{link}/visual_") for k in entities), link
        assert (
            len(
                _column(
                    entities[next(k for k in entities if k.startswith(f"/robot/{link}/visual_"))],
                    "Mesh3D:vertex_positions",
                )
            )
            >= 1
        )

    for root in ("tasks", "targets"):
        for tcp in ("left_tcp", "right_tcp"):
            batches = entities[f"/{root}/{tcp}"]
            assert _times(batches) == list(range(n))
            field = "anchor_pos" if root == "tasks" else "target_pos"
            k = info.anchors.index(tcp)
            got = np.array(_column(batches, "Transform3D:translation")).reshape(-1, 3)  # float32 in the file
            assert np.allclose(got, recording.frames[field][:, k], atol=1e-5)

    # the link poses are the forward kinematics of the recorded q: the right TCP's link moves with the frame
    tip = np.array(_column(entities["/robot/right_arm_7_link"], "Transform3D:translation")).reshape(-1, 3)
    assert np.linalg.norm(tip[-1] - tip[0]) > 1e-4

    for name in info.task_names:
        path = "/plots/Mean\\ activation\\ per\\ level/" + name.replace(" ", "\\ ")
        batches = entities[path]
        values = _column(batches, "Scalars:scalars")
        assert len(values) == n, name
        i = info.task_names.index(name)
        assert np.allclose(np.ravel(values), recording.frames["act_mean"][:, i])
    sim_time = [v.total_seconds() for v in _column(entities["/tasks/right_tcp"], "sim_time")]
    assert np.allclose(sim_time, recording.frames["t"], atol=1e-9)  # the simulation-time timeline [s]
    timelines = {n for batches in entities.values() for b in batches for n in b.schema.names}
    assert "log_time" not in timelines and {"sim_time", "frame"} <= timelines
    rate = [k for k in entities if k.startswith("/plots/") and "dτ" in k and "upper" in k]
    assert len(rate) == 1
    assert np.allclose(np.ravel(_column(entities[rate[0]], "Scalars:scalars")), recording.frames["tau_rate"])
    assert _column(entities[rate[0]], "unit") == [["N m/s"]]
    assert _column(entities[rate[0]], "SeriesLines:names") == [["‖dτ/dt‖ [N m/s]"]]

    from srwbc_viz.analysis.rerun_export import plotted_series

    series = plotted_series(info, recording.layout)
    assert len(series) > 60  # every plotted quantity: per level, joint, link, or a scalar
    plotted = {k for k in entities if k.startswith("/plots/")}
    assert len(plotted) == len(series)
    for path in plotted:
        assert len(_column(entities[path], "Scalars:scalars")) == n, path

    ellipsoids = [k for k in entities if k.startswith("/ellipsoids/")]
    assert {"/ellipsoids/left_tcp_position", "/ellipsoids/right_tcp_position"} <= set(ellipsoids)
    from srwbc_viz.viz.scene import FORCE_SCALE

    vectors = _column(entities["/wrenches"], "Arrows3D:vectors")
    assert len(vectors) == n and vectors[0] == [] and len(vectors[-1]) == 1  # the push from 0.1 s on
    assert np.allclose(vectors[-1][0], [0.0, 0.0, FORCE_SCALE * 30.0], atol=1e-6)
    origins = _column(entities["/wrenches"], "Arrows3D:origins")
    k = int(np.flatnonzero(recording.frames["wrench_active"][-1])[0])
    assert np.allclose(origins[-1][0], recording.frames["wrench_pos"][-1][k], atol=1e-5)
    assert "/contacts" in entities and "/wrench_torques" in entities


def test_run_rerun_writes_a_frame_every_10_ms(tmp_path):
    out = tmp_path / "run.rrd"
    code = main(["run", "sim1", "--duration", "0.2", "--out", str(tmp_path / "run"), "--quiet", "--rerun", str(out)])
    assert code == 0
    entities = _read(out)
    assert _times(entities["/tasks/right_tcp"]) == list(range(20))
    assert (tmp_path / "run" / "log.npz").exists()
