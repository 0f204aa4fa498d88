"""`srwbc-viz verify` (issue 23): the whole report path on the default robot (ideal and observer) and on Panda,
short runs; claims.json's structure; the default robot's claims; bad input in one line, skips with their reason.

Short runs: ``duration_scale`` 0.3 (the push, the twist, the table) and the stretch nearer its singularity
(``stretch_from`` 0.7 → ``stretch_fraction`` 1.2 of the way to the straightened arm, one leg out and back at the
default joint speed, so σ crosses the activation band as fast as in a full run); on the default robot the left
arm only (the push and the table then on the left hand).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from srwbc_viz.config import STATIC_CONFIG
from srwbc_viz.errors import SrwbcError
from srwbc_viz.verify import verify

SHORT = {"duration_scale": 0.3, "stretch_from": 0.7, "stretch_fraction": 1.2}
CLAIM_KEYS = {
    "name",
    "experiment",
    "task",
    "sensing",
    "measured",
    "comparison",
    "threshold",
    "unit",
    "passed",
    "detail",
}


@pytest.fixture(scope="module")
def default_robot(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify_default")
    overrides = {**SHORT, "end_effectors": ["left_tcp_position"]}  # sim1's first arm (the CI budget: one)
    data = verify(STATIC_CONFIG / "robot.toml", out, sensing="both", overrides=overrides, loop_seconds=1.0)
    return out, data


@pytest.fixture(scope="module")
def panda(panda_init):
    root = panda_init.parent  # the session's Panda from init (tests/conftest.py): root / "panda"
    out = root / "verify_report"
    data = verify(root / "panda" / "robot.toml", out, sensing="ideal", overrides=SHORT, loop_seconds=0.0)
    return root, out, data


def _check_structure(out: Path, data: dict, sensings: tuple[str, ...]) -> None:
    on_disk = json.loads((out / "claims.json").read_text())
    assert on_disk == json.loads(json.dumps(data, default=str))
    assert set(on_disk) >= {"robot", "sensing", "passed", "claims", "skipped", "choices", "end_effectors", "figures"}
    assert tuple(on_disk["sensing"]) == sensings
    assert on_disk["claims"], "no claim judged"
    for c in on_disk["claims"]:
        assert set(c) == CLAIM_KEYS, c
        assert c["sensing"] in sensings and c["comparison"] in ("≥", "≤")
        assert isinstance(c["passed"], bool) and isinstance(c["threshold"], float)
        if c["measured"] is not None:  # the verdict is the comparison, not a flag set elsewhere
            ok = c["measured"] >= c["threshold"] if c["comparison"] == "≥" else c["measured"] <= c["threshold"]
            assert ok == c["passed"], c
    assert on_disk["passed"] == all(c["passed"] for c in on_disk["claims"])
    for s in on_disk["skipped"]:
        assert set(s) == {"what", "reason"} and s["reason"]
    for c in on_disk["choices"]:
        assert set(c) == {"name", "value", "unit", "source", "meaning"}
    robot = on_disk["robot"]
    assert robot["n"] > 0 and robot["step_median_us"] > 0 and robot["headless_speedup"] > 0
    report = (out / "report.md").read_text()
    for figure in on_disk["figures"]:
        assert (out / figure).stat().st_size > 10_000 and f"]({figure})" in report
    for c in on_disk["choices"]:  # every choice printed
        assert f"| {c['name']} |" in report
    for s in on_disk["skipped"]:
        assert s["reason"] in report
    for e in on_disk["experiments"]:  # each experiment a scenario file `srwbc-viz run` takes
        assert Path(e["scenario"]).is_file()


def test_default_robot_report(default_robot):
    """The whole path on the default robot, ideal and observer: files, structure, the robot's numbers (the live
    loop's realtime factor measured), both sensing columns in the table, the stretch figures."""
    out, data = default_robot
    _check_structure(out, data, ("ideal", "observer"))
    assert data["robot"]["n"] == 20
    assert data["robot"]["live_loop"]["realtime_factor"] > 0.5
    assert {"stretch_left_tcp_position.png", "impedance.png"} <= set(data["figures"])
    report = (out / "report.md").read_text()
    assert "| ideal | observer |" in report
    # the sideways stretch, as the paper's sim1 (the torso cannot move the hand along the arm's line there)
    assert [e["stretch_direction"] for e in data["end_effectors"]] == ["-y", "+y"]
    assert [e["task"] for e in data["experiments"] if e["kind"] == "stretch"] == ["left_tcp_position"] * 3


# The claims the default robot holds with either sensing in the short runs. Two fail and the test says so
# (docs/verify.md): smooth vs hard outside the singular intervals is 6–9 mm, not within the
# issue's 2 mm (the paper's own sim1: 12.1 vs 5.8 mm), and the table is touched by the forearm first, whose
# contact force is not collocated to the hand's task.
HOLDS = (
    "smooth activation removes the torque jumps",
    "strict priority: higher levels unchanged by the singularity",
    "desired impedance: steady displacement vs F/K",
    "the other end-effectors undisturbed (translation)",
    "the other end-effectors undisturbed (rotation)",
    "a disabled level's frame compliant through null-space compliance (30)",
    "… and back after the torque's removal",
)


@pytest.mark.parametrize("sensing", ["ideal", "observer"])
def test_default_robot_claims(default_robot, sensing):
    _, data = default_robot
    claims = [c for c in data["claims"] if c["sensing"] == sensing]
    for name in HOLDS:
        judged = [c for c in claims if c["name"] == name]
        assert judged, f"{name} not judged"
        assert all(c["passed"] for c in judged), judged
    ratio = [c["measured"] for c in claims if c["name"] == HOLDS[0]]
    assert len(ratio) == 1 and ratio[0] >= 5.0  # the singular intervals found
    # judged and kept in claims.json (in these short runs the stretch stays near its singularity: nothing may be
    # outside the singular intervals after the transient, then its measured figure is null and it fails)
    cost = [c for c in claims if c["name"] == "no tracking cost outside the singular intervals"]
    assert len(cost) == 1
    assert any(c["experiment"].startswith("contact") for c in claims)  # the table stood clear of the robot


def test_panda_report(panda):
    """Panda (one arm, fixed): the whole path; its stretch, push, twist and table run; the claims that need a
    second end-effector or a level above are skipped with the reason."""
    _root, out, data = panda
    _check_structure(out, data, ("ideal",))
    assert data["robot"]["n"] == 8
    kinds = {e["kind"] for e in data["experiments"]}
    assert kinds == {"stretch", "impedance", "contact"}
    reasons = {s["what"].split(" [")[0]: s["reason"] for s in data["skipped"]}
    assert reasons["decoupling of panda_hand_tcp_position"] == "no other end-effector to disturb"
    assert reasons["strict priority of panda_hand_tcp_position"] == "no task level above it"
    impedance = [c for c in data["claims"] if c["name"] == "desired impedance: steady displacement vs F/K"]
    assert impedance and impedance[0]["passed"]


def _controller_without(src: Path, dst: Path, kinds: tuple[str, ...]) -> None:
    """A copy of a controller.toml without the [[task]] tables of ``kinds``."""
    text = src.read_text()
    head, *tasks = text.split("[[task]]")
    keep = [t for t in tasks if not any(f'kind = "{k}"' in t for k in kinds)]
    dst.write_text(head + "".join("[[task]]" + t for t in keep))


def _robot_with_controller(root: Path, name: str, kinds: tuple[str, ...], verify_table: str = "") -> Path:
    folder = root / name
    folder.mkdir()
    src = root / "panda"
    _controller_without(src / "controller.toml", folder / "controller.toml", kinds)
    (folder / "robot.toml").write_text((src / "robot.toml").read_text() + verify_table)
    return folder / "robot.toml"


def test_no_end_effector_task_is_one_line(panda, tmp_path):
    root, _out, _data = panda
    robot = _robot_with_controller(root, "no_ee", ("translation", "rotation"))
    proc = subprocess.run(
        [sys.executable, "-m", "srwbc_viz.cli", "verify", str(robot), "--out", str(tmp_path / "cli")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "no end-effector task" in proc.stderr and "posture (posture)" in proc.stderr


def test_no_posture_level_is_skipped_with_reason(panda, tmp_path):
    root, _out, _data = panda
    robot = _robot_with_controller(root, "no_posture", ("posture",), '\n[verify]\nexperiments = ["impedance"]\n')
    data = verify(robot, tmp_path / "out", sensing="ideal", overrides={"duration_scale": 0.2}, loop_seconds=0.0)
    reasons = [s["reason"] for s in data["skipped"]]
    assert "the hierarchy has no posture level" in reasons
    assert any("no null-space compliance (30)" in r for r in reasons)  # the twist not built
    assert "the hierarchy has no posture level" in (tmp_path / "out" / "report.md").read_text()


def test_stretch_that_never_reaches_the_singularity_is_skipped(panda, tmp_path):
    """stretch_fraction 0.3: the arm's reference stops short of its straightened configuration, no singular
    interval in the log: the stretch's claims are not judged, the report says why."""
    root, _out, _data = panda
    table = '\n[verify]\nexperiments = ["stretch"]\nstretch_from = 0.1\nstretch_fraction = 0.3\n'
    robot = _robot_with_controller(root, "short_stretch", (), table)
    data = verify(robot, tmp_path / "out", sensing="ideal", overrides={"duration_scale": 0.2}, loop_seconds=0.0)
    assert not data["claims"] and not data["passed"]
    (reason,) = [s["reason"] for s in data["skipped"] if s["what"].startswith("stretch")]
    assert reason.startswith("stretch unreachable: no singular interval")
    assert reason in (tmp_path / "out" / "report.md").read_text()


def test_unknown_verify_key_names_the_allowed(panda, tmp_path):
    root, _out, _data = panda
    robot = _robot_with_controller(root, "bad_key", (), "\n[verify]\nstretch_lenght = 0.5\n")
    with pytest.raises(SrwbcError, match=r"verify\.stretch_lenght.*allowed: duration_scale"):
        verify(robot, tmp_path / "out", loop_seconds=0.0)


def test_the_section_v_figures_verify_reproduces_are_the_paper_pages():
    """verify judges the default robot's sim1/sim2 against these figures: they must be the ones docs/paper.md
    publishes (a figure regenerated there and not here would make verify compare against a stale number)."""
    from srwbc_viz.config import REPO_ROOT
    from srwbc_viz.verify.claims import README_SECTION_V

    page = (REPO_ROOT / "docs" / "paper.md").read_text()
    for what, (unit, value) in README_SECTION_V.items():
        shown = f"{value * 1000:g}" if unit == "m" else f"{value:g}"
        assert shown in page, (what, shown)
