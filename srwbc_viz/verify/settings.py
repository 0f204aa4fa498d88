r"""The sizes and thresholds of ``verify``: each one derived from the robot (or the paper's claim), overridable in
the ``[verify]`` table of robot.toml, and every choice recorded with where it came from (the report prints them).

Sizes (ℓ: the end-effector's reach, K: its translation stiffness, see :mod:`.geometry`):

* the stretch: the arm's joints from home + ``stretch_from`` (q* − home) through q* (the straightened arm at the
  boundary along u) to home + ``stretch_fraction`` (q* − home), and back, twice, as sim1 passes its arms through
  the stretched configuration; each leg's time the joint travel / ``stretch_speed`` (the norm of the arm's joint
  velocity, on average) — not shortened by ``duration_scale``, which halves the legs instead: how fast σ
  crosses the activation band is what the smoothness claim is about;
* the push: a displacement d = clip(``displacement_ratio`` ℓ, 2 cm, 10 cm) as the force F = K d along the world
  axis least aligned with u (the hand is not pushed into its stretch), at most half the chain's capacity
  min_j effort_j / lever_j (lever: the joint's distance to the frame);
* the twist on the disabled orientation level: τ = ``twist_angle`` × the smallest posture stiffness of the chain,
  at most half the chain's smallest effort;
* the table: its top ``table_clearance`` below the frame at home, the target ``table_depth`` below the top.

Thresholds (the paper's claims as the issue states them): ``torque_rate_ratio`` (max ‖dτ/dt‖ hard / smooth ≥),
``tracking_cost`` [m] (smooth vs hard outside the singular intervals), ``priority_tolerance`` [m or rad] (a
higher level's error inside vs outside the singular intervals), ``impedance_error`` (relative, F/K),
``undisturbed_position`` [m], ``undisturbed_rotation`` [rad], ``twist_return`` [rad] (the disabled frame back),
``contact_error`` (relative, K·depth).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from srwbc_viz.errors import ConfigError

__all__ = ["DEFAULTS", "EXPERIMENTS", "Choice", "VerifySettings", "read_settings"]

#: The experiments verify knows, in the report's order ("paper": the shipped sim1/sim2, on the paper's robot only).
EXPERIMENTS = ("stretch", "impedance", "contact", "paper")

#: name: (default, unit, meaning). Sizes derived from the robot are computed from these by :mod:`.plan`.
DEFAULTS: dict[str, tuple[float | list, str, str]] = {
    "duration_scale": (1.0, "", "every time of the experiments × this (short runs for CI)"),
    "stretch_fraction": (1.5, "", "the arm's reference goes to home + this × (q* − home): > 1 passes q*"),
    "stretch_from": (0.5, "", "the stretch starts at home + this × (q* − home)"),
    "stretch_speed": (0.7, "rad/s", "the arm's mean joint speed (norm) along a leg of the stretch (sim1's: about 0.7)"),
    "displacement_ratio": (0.1, "", "steady displacement under the push, as a fraction of ℓ (2–10 cm)"),
    "push_time": (3.0, "s", "the push's duration"),
    "twist_angle": (0.2, "rad", "the twist's torque as this × the chain's smallest posture stiffness"),
    "twist_time": (2.0, "s", "the twist's duration, and the time to settle after it"),
    "table_clearance": (0.03, "m", "the table's top below the frame at home"),
    "table_depth": (0.05, "m", "the target below the table's top"),
    "torque_rate_ratio": (5.0, "", "claim: max ‖dτ/dt‖ hard / smooth ≥ this"),
    "tracking_cost": (0.002, "m", "claim: smooth vs hard max error outside the singular intervals within this"),
    "priority_tolerance": (0.001, "m or rad", "claim: a higher level's max error inside ≤ outside + this"),
    "impedance_error": (0.05, "", "claim: |displacement − F/K| / (F/K) ≤ this"),
    "undisturbed_position": (0.001, "m", "claim: the other end-effectors' max position error ≤ this"),
    "undisturbed_rotation": (0.001, "rad", "claim: the other end-effectors' max rotation error ≤ this"),
    "twist_return": (0.005, "rad", "claim: the disabled frame's angle 2 s after the twist ≤ before + this"),
    "contact_error": (0.05, "", "claim: |f_n / (K_n depth) − 1| ≤ this"),
    "experiments": (list(EXPERIMENTS), "", "which experiments to run"),
    "end_effectors": ([], "", "the translation tasks to verify (empty: all; the push and the table: the first)"),
}


@dataclass(frozen=True)
class Choice:
    """One size or threshold as the report prints it: its value, unit, where it came from and why."""

    name: str
    value: object
    unit: str
    source: str  # "default", "robot.toml [verify]", "command line", "derived"
    meaning: str


@dataclass
class VerifySettings:
    """The settings of one verify run: ``values`` by name, ``choices`` in the order they were made."""

    values: dict[str, object]
    choices: list[Choice] = field(default_factory=list)

    def __getitem__(self, name: str):
        return self.values[name]

    def derive(self, name: str, value, unit: str, meaning: str) -> object:
        """A size derived from the robot, recorded as a choice."""
        self.values[name] = value
        self.choices.append(Choice(name, value, unit, "derived", meaning))
        return value


def read_settings(robot_file: Path, overrides: dict | None = None) -> VerifySettings:
    """The defaults, then robot.toml's ``[verify]`` table, then ``overrides`` (the command line's).

    Raises:
        ConfigError: An unknown key (the allowed ones named) or a value of the wrong type.
    """
    with Path(robot_file).open("rb") as f:
        table = tomllib.load(f).get("verify", {})
    if not isinstance(table, dict):
        raise ConfigError(robot_file, "verify", "expected a table of verify settings")
    values: dict[str, object] = {}
    choices: list[Choice] = []
    sources = [("robot.toml [verify]", table), ("command line", overrides or {})]
    for name, (default, unit, meaning) in DEFAULTS.items():
        value, source = default, "default"
        for where, given in sources:
            if name in given:
                value, source = given[name], where
        values[name] = _checked(robot_file, name, value, default)
        choices.append(Choice(name, values[name], unit, source, meaning))
    for _where, given in sources:
        for key in given:
            if key not in DEFAULTS:
                raise ConfigError(robot_file, f"verify.{key}", f"unknown key; allowed: {', '.join(DEFAULTS)}")
    return VerifySettings(values, choices)


def _checked(path: Path, name: str, value, default):
    if name == "end_effectors":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(path, f"verify.{name}", "expected a list of translation task names")
        return list(value)
    if isinstance(default, list):
        if not isinstance(value, list) or any(v not in EXPERIMENTS for v in value):
            raise ConfigError(path, f"verify.{name}", f"expected a list of {', '.join(EXPERIMENTS)}")
        return list(value)
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigError(path, f"verify.{name}", f"expected a number > 0, got {value!r}")
    return float(value)
