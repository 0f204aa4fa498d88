"""Commands into the simulation: what the GUI, scenario events and scripts may ask for.

Commands are small frozen dataclasses (picklable, they cross the process boundary). The engine
validates each one against the running robot and controller before it changes anything; a bad one
raises :class:`CommandError` with the reason and is never applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from srwbc_viz.errors import SrwbcError

__all__ = [
    "ApplyWrench",
    "ClearTarget",
    "ClearWrench",
    "Command",
    "CommandError",
    "LoadScenario",
    "Pause",
    "Reset",
    "Resume",
    "SetActivationWidth",
    "SetEnabled",
    "SetGains",
    "SetNullSpaceCompliance",
    "SetSpeed",
    "SetTarget",
    "SetThreshold",
    "SetTransition",
    "SingleStep",
    "SpringWrench",
    "check_vector",
]

MAX_FORCE = 2000.0  # [N] largest force (and N m torque) a command may apply
SPEED_RANGE = (0.05, 4.0)


class CommandError(SrwbcError):
    """A command was rejected; the message says why. Nothing was applied."""


def check_vector(value, size: int, what: str, bound: float | None = None) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise CommandError(f"{what} must be {size} numbers, got {value!r}") from None
    if len(values) != size or not all(math.isfinite(v) for v in values):
        raise CommandError(f"{what} must be {size} finite numbers, got {value!r}")
    if bound is not None and math.sqrt(sum(v * v for v in values)) > bound:
        raise CommandError(f"{what} magnitude must be ≤ {bound:g}, got {math.sqrt(sum(v * v for v in values)):.4g}")
    return values


@dataclass(frozen=True)
class Command:
    """Base class. ``loop_level`` commands are handled by the realtime loop, not the engine."""

    loop_level = False


@dataclass(frozen=True)
class SetEnabled(Command):
    """Enable or disable a task: its threshold fades by the disable factor (hierarchy unchanged)."""

    task: str
    enabled: bool


@dataclass(frozen=True)
class SetThreshold(Command):
    """A task's threshold as its largest reflected mass [kg] or inertia [kg m²]."""

    task: str
    max_reflected_inertia: float


@dataclass(frozen=True)
class SetActivationWidth(Command):
    """A task's activation width ratio h/δ, 0 < ratio < 1."""

    task: str
    ratio: float


@dataclass(frozen=True)
class SetGains(Command):
    """A task's stiffness and/or damping diagonal (m numbers each, None: unchanged)."""

    task: str
    stiffness: tuple[float, ...] | None = None
    damping: tuple[float, ...] | None = None


@dataclass(frozen=True)
class SetTarget(Command):
    """Hold a task's reference at a fixed target (overrides the scenario trajectory for that task).

    ``position``: translation [m] (3), rotation (w, x, y, z) quaternion (4) or 3×3 matrix, platform
    (x, y, yaw), posture joint values (m).
    """

    task: str
    position: tuple


@dataclass(frozen=True)
class ClearTarget(Command):
    """Give a task back to the scenario trajectory."""

    task: str


@dataclass(frozen=True)
class SetTransition(Command):
    """Transition mode: "smooth" (17), "hard" (step truncation) or "dls"."""

    mode: str


@dataclass(frozen=True)
class SetNullSpaceCompliance(Command):
    on: bool


@dataclass(frozen=True)
class ApplyWrench(Command):
    """A constant external wrench (world axes) at ``point`` (link frame) of ``link``; replaces the
    wrench with the same ``id``."""

    id: str
    link: str
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SpringWrench(Command):
    """A spring pulling ``point`` (link frame) of ``link`` towards ``target`` (world) — a drag, like
    MuJoCo's viewer perturbation: F = stiffness·(target − p) − damping·ṗ, |F| ≤ MAX_FORCE."""

    id: str
    link: str
    target: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stiffness: float = 300.0
    damping: float = 30.0


@dataclass(frozen=True)
class ClearWrench(Command):
    """Remove the wrench ``id`` (None: all wrenches)."""

    id: str | None = None


@dataclass(frozen=True)
class Reset(Command):
    """Back to the scenario's initial state (also recovers from a divergence)."""


@dataclass(frozen=True)
class Pause(Command):
    loop_level = True


@dataclass(frozen=True)
class Resume(Command):
    loop_level = True


@dataclass(frozen=True)
class SingleStep(Command):
    """Advance a paused simulation by ``count`` control steps."""

    count: int = 1
    loop_level = True


@dataclass(frozen=True)
class SetSpeed(Command):
    """Realtime factor target (1: wall-clock time)."""

    factor: float
    loop_level = True


@dataclass(frozen=True)
class LoadScenario(Command):
    """Replace the running scenario (a name in static_config/scenarios or a path)."""

    scenario: str
    loop_level = True
