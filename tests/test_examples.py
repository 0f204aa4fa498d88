"""Every script of examples/ runs as a user runs it (``python examples/NAME.py --quick``) and does what its
docstring says: each test checks the script's printed result (and the files it writes) against the run."""

from __future__ import annotations

import ast
import importlib.util
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from srwbc_viz.config import REPO_ROOT

EXAMPLES = REPO_ROOT / "examples"


def _run(name: str, *args: str, timeout: float = 240.0) -> dict[str, str]:
    """Run an example; its ``key: value`` lines."""
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = {}
    for line in proc.stdout.splitlines():
        key, sep, value = line.partition(": ")
        if sep and key.isidentifier():
            out[key] = value
    return out


def _value(text: str):
    return ast.literal_eval(text)


def test_every_example_has_a_docstring_saying_how_to_run_it():
    scripts = sorted(EXAMPLES.glob("*.py"))
    assert len(scripts) == 5
    for script in scripts:
        doc = ast.get_docstring(ast.parse(script.read_text()))
        assert doc and f"python examples/{script.name}" in doc and "--quick" in doc, script.name


@pytest.mark.skipif(
    not any((Path(p) / "cmeel.prefix/share/example-robot-data").is_dir() for p in sys.path),
    reason="needs example-robot-data (the test extra has it)",
)
def test_panda_in_a_plain_mujoco_loop_tracks_the_circle():
    out = _run("panda_mujoco_loop.py", "--quick")
    assert int(out["steps"]) == 1000
    assert float(out["hand_error_rms_mm"]) < 2.0 and float(out["hand_error_final_mm"]) < 1.0
    assert 0.0 < float(out["max_effort_ratio"]) <= 1.0


def test_plot_activations_draws_the_level_of_the_log(tmp_path):
    figure = tmp_path / "act.png"
    out = _run("plot_activations.py", "--quick", "--out", str(figure))
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and figure.stat().st_size > 10_000
    log = np.load(tmp_path / "sim1_run" / "log.npz")
    level = list(log["task_names"]).index("right_tcp_position") + 1
    assert _value(out["min_activation"]) == pytest.approx(log[f"act_{level}"].min(axis=0).tolist(), abs=1e-6)
    assert int(out["steps"]) == len(log["t"]) == 7000
    # sim1's first singular interval: the third direction of the right hand switched off for a while
    assert _value(out["min_activation"])[2] < 0.01 and _value(out["seconds_below_full"])[2] > 0.5


def test_a_task_kind_in_one_file_from_a_controller_toml(tmp_path):
    out = _run("custom_task_kind.py", "--quick", "--out", str(tmp_path))
    assert out["kind"] == "FrameHeightTask (frame_height)"
    assert 'kind = "frame_height"' in (tmp_path / "controller.toml").read_text()
    rise = float(out["elbow_height_m"]) - float(out["elbow_start_m"])
    assert rise == pytest.approx(0.05, abs=0.002) and float(out["elbow_error_mm"]) < 2.0
    assert float(out["right_hand_error_mm"]) < 1.0 and float(out["left_hand_error_mm"]) < 1.0


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs the sweep extra (ray)")
def test_a_sweep_and_its_report(tmp_path):
    import json

    study = tmp_path / "study"
    out = _run("sweep_threshold.py", "--quick", "--out", str(study))
    assert int(out["runs"]) == 2
    rows = _value(out["by_threshold"])
    assert sorted(rows) == [10.0, 40.0] and all(r["status"] == "ok" for r in rows.values())
    assert {"tradeoff.png", "vs_task.right_tcp_position.max_reflected_inertia.png"} <= set(_value(out["report"]))
    for run in (study / "runs").iterdir():  # the printed table is the runs' own metrics
        metrics = json.loads((run / "metrics.json").read_text())
        threshold = float(metrics["sweep"]["settings"]["task.right_tcp_position.max_reflected_inertia"])
        assert rows[threshold]["max_tau_rate"] == pytest.approx(metrics["sweep"]["metrics"]["max_tau_rate"], abs=1e-3)


def _free_pair() -> int:
    """A port p with p + 1 free too (the page's and the command endpoint's)."""
    for _ in range(50):
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            with socket.socket() as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
            return port
    raise RuntimeError("no two free ports in a row")


def test_driving_the_running_server_from_python():
    out = _run("drive_server.py", "--quick", "--port", str(_free_pair()))
    assert out["set_target"] == "True" and float(out["right_hand_rise_mm"]) == pytest.approx(50.0, abs=3.0)
    assert float(out["right_hand_error_mm"]) < 3.0
    assert out["push"] == "True" and float(out["left_hand_drop_mm"]) == pytest.approx(20.0, abs=3.0)  # F/K
    assert out["refused"] == "True" and "unknown task 'no_such_task'" in out["refusal"]
    assert out["paused"] == "True"
