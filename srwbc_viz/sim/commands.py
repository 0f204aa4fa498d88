"""Commands into the simulation: what the GUI, scenario events and scripts may ask for.

Commands are small frozen dataclasses (picklable, they cross the process boundary). The engine
validates each one against the running robot and controller before it changes anything; a bad one
raises :class:`CommandError` with the reason and is never applied.

Between processes a command travels in a :class:`Request` with an id, and its answer is an
:class:`Ack` carrying the same id: two identical commands never take each other's answers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from srwbc_viz.errors import SrwbcError

__all__ = [
    "Ack",
    "ApplyWrench",
    "ClearTarget",
    "ClearWrench",
    "Command",
    "CommandError",
    "GetStats",
    "LoadScenario",
    "Pause",
    "Quit",
    "Request",
    "Reset",
    "ResetStats",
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
    "TaskCommand",
    "check_flag",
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


def check_flag(value, what: str) -> bool:
    if not isinstance(value, bool | int) or value not in (0, 1):
        raise CommandError(f"{what} must be true or false, got {value!r}")
    return bool(value)


@dataclass(frozen=True)
class Command:
    """Base class. ``loop_level`` commands are handled by the realtime loop, not the engine."""

    loop_level = False


class Request(NamedTuple):
    """A command on its way to the loop process, with the id its :class:`Ack` will carry."""

    id: int
    command: Command


class Ack(NamedTuple):
    """The loop's answer to request ``request_id``: accepted (``ok``) or rejected with ``reason``."""

    request_id: int
    ok: bool
    reason: str = ""


@dataclass(frozen=True)
class TaskCommand(Command):
    """A command about one task (by name)."""

    task: str


@dataclass(frozen=True)
class SetEnabled(TaskCommand):
    """Enable or disable a task: its threshold fades by the disable factor (hierarchy unchanged)."""

    enabled: bool


@dataclass(frozen=True)
class SetThreshold(TaskCommand):
    """A task's threshold as its largest reflected mass [kg] or inertia [kg m²]."""

    max_reflected_inertia: float


@dataclass(frozen=True)
class SetActivationWidth(TaskCommand):
    """A task's activation width ratio h/δ, 0 < ratio < 1."""

    ratio: float


@dataclass(frozen=True)
class SetGains(TaskCommand):
    """A task's stiffness and/or damping diagonal (m numbers each, None: unchanged)."""

    stiffness: tuple[float, ...] | None = None
    damping: tuple[float, ...] | None = None


@dataclass(frozen=True)
class SetTarget(TaskCommand):
    """Hold a task's reference at a fixed target (overrides the scenario trajectory for that task).

    ``position``: translation [m] (3), rotation (w, x, y, z) quaternion (4) or 3×3 matrix, platform
    (x, y, yaw), posture joint values (m).
    """

    position: tuple


@dataclass(frozen=True)
class ClearTarget(TaskCommand):
    """Give a task back to the scenario trajectory."""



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


@dataclass(frozen=True)
class GetStats(Command):
    """Ask the loop for its whole-run statistics (answered with a Stats message)."""

    loop_level = True


@dataclass(frozen=True)
class ResetStats(Command):
    """Start the loop's whole-run statistics afresh."""

    loop_level = True


@dataclass(frozen=True)
class Quit(Command):
    """End the loop process."""

    loop_level = True
