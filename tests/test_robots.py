"""Your own robot in two commands: robots of the example-robot-data package, straight from their unedited
URDFs, through `srwbc-viz init` and then `run`, `check` and the browser."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from srwbc_viz.config import REPO_ROOT
from srwbc_viz.scenario import load_scenario
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.engine import Engine

ROBOTS_DIR = next(
    (
        Path(p) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        for p in sys.path
        if (Path(p) / "cmeel.prefix" / "share" / "example-robot-data" / "robots").is_dir()
    ),
    None,
)
pytestmark = pytest.mark.skipif(
    ROBOTS_DIR is None, reason="the robot tests need `pip install example-robot-data` (the test extra has it)"
)
# name: (URDF under robots/, init options, joints after init)
ROBOTS = {
    "panda": ("panda_description/urdf/panda.urdf", [], 8),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", [], 6),
    "tiago": ("tiago_description/robots/tiago.urdf", ["--base", "planar", "--lock", "hand_*"], 13),
    "talos": ("talos_data/robots/talos_full_v2.urdf", [], 32),
    "pr2": ("pr2_description/urdf/pr2.urdf", ["--base", "planar"], 23),
}
PUSH = 20.0  # [N]


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "srwbc_viz.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=900
    )


@pytest.fixture(scope="module")
def initialised(tmp_path_factory):
    """`srwbc-viz init` of every robot, once: name -> (folder, init's output)."""
    if ROBOTS_DIR is None:
        pytest.skip("example-robot-data's robots folder not found")
    root = tmp_path_factory.mktemp("robots")
    out = {}
    for name, (urdf, options, _n) in ROBOTS.items():
        proc = _cli("init", str(ROBOTS_DIR / urdf), "--out", str(root / name), *options, cwd=root)
        assert proc.returncode == 0, f"{name}: {proc.stderr}"
        out[name] = (root / name, proc.stdout)
    return out


@pytest.mark.parametrize("name", list(ROBOTS))
def test_init_then_run_three_seconds(initialised, name):
    """`init` then `run --duration 3` finishes without divergence; the URDF is read as it is (the joints the
    controller gets: continuous joints unbounded, mimic joints following, locked hands out); `check` prints
    each task's reflected mass or inertia at home against its limit, none truncated."""
    folder, _ = initialised[name]
    proc = _cli(
        "run", str(folder / "free.toml"), "--duration", "3", "--out", str(folder / "run"), "--quiet", cwd=folder
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert not metrics["diverged"] and metrics["sim_time_s"] == pytest.approx(3.0)
    assert (folder / "run" / "log.npz").is_file()
    check = _cli("check", str(folder / "free.toml"), cwd=folder)
    assert check.returncode == 0, check.stderr
    ends = ("_position", "_orientation")
    rows = [line for line in check.stdout.splitlines() if line.split() and line.split()[0].endswith(ends)]
    assert rows and all(line.rstrip().endswith("ok") or " ok " in line for line in rows), check.stdout
    assert all(("kg" in line) for line in rows)
    assert "truncated" not in check.stdout and "fading" not in check.stdout
    scenario = load_scenario(folder / "free.toml")
    assert len(scenario.robot.description.joints) == ROBOTS[name][2]


@pytest.mark.parametrize("name", list(ROBOTS))
def test_no_task_is_truncated_at_home_and_a_push_gives_the_desired_impedance(initialised, name):
    """At home every direction of every task is fully active (activation 1 below the rank); a 20 N push at
    each end-effector along world z moves it by F/K (within 10 %) once settled."""
    folder, _ = initialised[name]
    scenario = load_scenario(folder / "free.toml")
    engine = Engine(scenario)
    engine.step()
    for level in engine.last.diagnostics.levels:
        assert np.all(level.activation[: level.rank] == 1.0), (level.name, level.activation)
    ctrl = engine.controller
    for task in ctrl.tasks:
        if task.kind != "translation":
            continue
        engine.reset()
        for _ in range(200):
            engine.step()
        p0 = engine.world.link_pose(task.frame)[0].copy()
        engine.apply(C.ApplyWrench("push", task.frame, (0.0, 0.0, PUSH)))
        for _ in range(2500):
            engine.step()
        assert engine.diverged is None
        moved = engine.world.link_pose(task.frame)[0][2] - p0[2]
        stiffness = ctrl.gains(task.name)[0][2, 2]
        assert moved == pytest.approx(PUSH / stiffness, rel=0.1), (task.name, moved, PUSH / stiffness)


def _self_contacts(world) -> list[tuple[str, str, float]]:
    """MuJoCo's contacts between robot geoms (the floor left out): (body, body, dist [m])."""
    m, d = world.model, world.data
    floor = m.geom("floor").id
    return [
        (m.body(m.geom_bodyid[c.geom1]).name, m.body(m.geom_bodyid[c.geom2]).name, float(c.dist))
        for c in d.contact[: d.ncon]
        if floor not in (c.geom1, c.geom2)
    ]


@pytest.mark.parametrize("name", list(ROBOTS))
def test_free_play_with_limits_and_collision_has_no_self_contact(initialised, name):
    """Each robot as init wrote it, with joint limits and collision geometry on (its <collision> meshes as
    convex hulls), holds its home for 10 s of free play: no divergence, no contact between two of its links at
    home or at rest, no link below the floor; `check` counts the pairs and finds no self-contact."""
    folder, _ = initialised[name]
    text = (folder / "robot.toml").read_text()
    assert "[robot.collision]" in text and "enabled = true" in text
    scenario = load_scenario(folder / "free.toml")
    assert scenario.robot.collision.enabled and scenario.robot.joint_limits is not None
    engine = Engine(scenario)
    world = engine.world
    assert any(world.model.geom_group == 3)
    world_contacts = _self_contacts(world)
    assert not world_contacts, world_contacts
    for _ in range(10_000):
        engine.step()
    assert engine.diverged is None
    assert not _self_contacts(world), _self_contacts(world)
    floor = world.model.geom("floor").id
    assert all(world.data.contact[k].dist > -0.005 for k in range(world.data.ncon)), name
    assert sum(floor in (c.geom1, c.geom2) for c in world.data.contact[: world.data.ncon]) == 0
    check = _cli("check", str(folder / "free.toml"), cwd=folder)
    assert (
        check.returncode == 0
        and "link pairs checked" in check.stdout
        and "self-contact at the start posture: none" in check.stdout
    ), check.stdout


def test_tiago_pro_gets_a_home_without_its_gripper_in_the_base(tmp_path):
    """TIAGo Pro on a planar base (a robot not used before): at its joints' zero (moved off a singular posture)
    the right gripper hangs inside the mobile base; init moves the arm toward the middle of its ranges until no
    pair touches, says so, and the robot holds that home in free play without a self-contact."""
    urdf = ROBOTS_DIR / "tiago_pro_description" / "robots" / "tiago_pro.urdf"
    proc = _cli("init", str(urdf), "--out", str(tmp_path / "tp"), "--base", "planar", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    home_line = next(
        line for line in (tmp_path / "tp" / "robot.toml").read_text().splitlines() if "Home posture" in line
    )
    assert "moved out of contact" in home_line and "base_link–gripper_right" in home_line, home_line
    scenario = load_scenario(tmp_path / "tp" / "free.toml")
    engine = Engine(scenario)
    assert not _self_contacts(engine.world)
    for _ in range(10_000):
        engine.step()
    assert engine.diverged is None and not _self_contacts(engine.world)


def test_each_robots_page_shows_the_robot(initialised):
    """`serve --robot DIR/robot.toml` for each robot: the camera frames the robot, whose pixels are in view
    (the screenshot varies inside the robot's projected bounding box; tests/artifacts/robot_<name>.png)."""
    browser = pytest.importorskip("test_browser")
    from srwbc_viz.viz.app import App

    artifacts = Path(__file__).parent / "artifacts"
    artifacts.mkdir(exist_ok=True)
    profile = browser.tempfile.mkdtemp(prefix="srwbc-chromium-")
    with browser.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile,
            executable_path=browser.CHROMIUM,
            headless=True,
            args=browser.BROWSER_ARGS,
            viewport=browser.VIEWPORT,
        )
        try:
            for name, (folder, _) in initialised.items():
                app = App(port=browser._free_port(), scenario=str(folder / "robot.toml")).start()
                try:
                    browser.wait_for(app, lambda f: f["t"] > 0.2, f"{name} running", 120)
                    gui = browser.open_gui(ctx, app)
                    lo, hi = app.robot.bounding_box(visuals=app.scene.visuals)
                    corners = np.array(
                        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
                    )
                    px = np.array([browser.project(app, gui, c) for c in corners])
                    shot = browser._screenshot(gui, artifacts / f"robot_{name}.png")
                    h, w = shot.shape[:2]
                    x0, y0 = np.clip(px.min(axis=0).astype(int), 0, [w - 1, h - 1])
                    x1, y1 = np.clip(px.max(axis=0).astype(int), 0, [w - 1, h - 1])
                    assert x1 - x0 > 0.15 * w or y1 - y0 > 0.15 * h, f"{name}: the robot is tiny in view"
                    assert x0 < x1 and y0 < y1, f"{name}: the robot is not in view"
                    region = shot[y0:y1, x0:x1]
                    assert region.std() > 8.0, f"{name}: the robot's box on the page looks blank"
                    assert app.controls.scenario.value in app._scenario_choices(), name
                    gui.page.close()
                finally:
                    app.stop()
        finally:
            ctx.close()
            browser.shutil.rmtree(profile, ignore_errors=True)


def test_init_errors_are_one_line(tmp_path):
    """A wrong --tcp, a URDF that is not there: one line, exit code 2."""
    urdf = ROBOTS_DIR / ROBOTS["panda"][0]
    for args, expect in (
        (["init", str(urdf), "--out", str(tmp_path / "a"), "--tcp", "nose"], "nose"),
        (["init", str(tmp_path / "none.urdf"), "--out", str(tmp_path / "b")], "does not exist"),
    ):
        proc = _cli(*args, cwd=tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and expect in lines[0], proc.stderr


def test_the_wheel_works_from_any_folder(tmp_path):
    """A wheel built from the repository carries static_config/ and models/: in a fresh venv, from a temporary
    folder, `srwbc-viz run sim1 --duration 1` writes its log."""
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(REPO_ROOT), "-w", str(wheels)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr
    # the fresh venv sees only the wheel: with PYTHONPATH at a source tree (whose egg-info the wheel build
    # leaves there) pip would take the package as installed already and install nothing
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    pip = subprocess.run(
        [str(venv / "bin" / "pip"), "install", "-q", *map(str, wheels.glob("*.whl"))],
        capture_output=True,
        text=True,
        timeout=1200,
        env=env,
    )
    assert pip.returncode == 0, pip.stderr[-2000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    run = subprocess.run(
        [str(venv / "bin" / "srwbc-viz"), "run", "sim1", "--duration", "1", "--out", "o", "--quiet"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        timeout=1200,
        env=env,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (elsewhere / "o" / "log.npz").is_file()
    where = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import srwbc_viz.config as c; print(c.STATIC_CONFIG)"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        timeout=300,
        env=env,
    ).stdout.strip()
    assert Path(where).is_relative_to(venv), where  # the wheel's own copy, not the repository's


def test_the_docs_library_example_runs_on_panda():
    """The library block of "The controller in your own loop" (docs/own-loop.md), as written, on Panda's
    unedited URDF (its placeholders given values): the limit levels from the library's own classes, the
    self-collision level from the URDF's collision shapes, torque limits on; a step gives finite torques within
    Panda's efforts."""
    import re

    import numpy as np
    import pinocchio

    page = REPO_ROOT / "docs" / "own-loop.md"
    code = re.search(r"<!-- library-example -->\s*```python\n(.*?)\n```", page.read_text(), re.S)
    assert code, "docs/own-loop.md has no block after <!-- library-example -->"
    source = code.group(1)
    urdf = ROBOTS_DIR / ROBOTS["panda"][0]
    line = 'urdf, package_dirs = "my_robot.urdf", ["."]'
    assert line in source and '"tool0"' in source
    source = source.replace(line, f"urdf, package_dirs = {str(urdf)!r}, [{str(ROBOTS_DIR.parent.parent)!r}]")
    source = source.replace('"tool0"', '"panda_hand"')
    model = pinocchio.buildModelFromUrdf(str(urdf))
    q = pinocchio.neutral(model)
    q[3] = -1.5  # (elbow bent: away from the stop at 0 -- Panda's joint4 range is [-3.07, -0.07])
    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, q)
    p = data.oMf[model.getFrameId("panda_hand")].translation + [0.0, 0.0, -0.02]
    names = {
        "armature": 0.1,
        "p": p,
        "v": np.zeros(3),
        "a": np.zeros(3),
        "q": q,
        "dq": np.zeros(model.nv),
        "t": 0.0,
        "force": np.zeros(3),
        "tau_ext": np.zeros(model.nv),
    }
    exec(compile(source, "docs/own-loop.md (library example)", "exec"), names)
    tau, diag = names["tau"], names["diag"]
    assert len(diag.torque_scale) == len(names["tasks"])
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= model.effortLimit + 1e-9)
    assert [t.name for t in names["ctrl"].tasks][:2] == ["limits", "self_collision"]
    assert len(names["tasks"][1].geometry.collisionPairs) > 0  # the URDF's collision shapes
