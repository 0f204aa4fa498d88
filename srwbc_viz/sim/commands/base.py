"""The base of every command, the checks commands share, and how commands travel and are stored.

Commands are small frozen dataclasses (picklable, they cross the process boundary). Each is checked twice
by the same code before anything changes: :meth:`Command.validate` checks what needs no context (types,
NaN and ±inf, magnitudes, known choices; controller parameters by their schema in
:mod:`srwbc_viz.control.params`) where a command enters — :meth:`SimProcess.send
<srwbc_viz.sim.process.SimProcess.send>` in the GUI process, and again in the loop and the engine, since an
unpickled dataclass never ran any check — and :meth:`Command.apply` checks it against the running robot and
controller (unknown tasks and links, shapes) before it changes anything. A bad command raises
:class:`CommandError` with the reason and is never applied, in part or whole.

A command class says, besides its fields and checks, what it does and what state it is part of:

- ``apply(engine)`` (engine commands) or ``run(runner)`` (loop-level commands: pause, speed, scenario, ...;
  ``answer(loop, request_id)`` for those the loop answers itself, such as the statistics);
- ``carried_by``: which of a restart of the loop process (:data:`RESTART`), the ghost joining the main robot
  (:data:`GHOST`) and Reset (:data:`RESET`) keep the state it sets, and ``capture(engine)``: that state of an
  engine now, as commands of the class that re-create it (:meth:`Engine.capture
  <srwbc_viz.sim.engine.Engine.capture>` collects them over every class).

Every subclass registers by its name (:func:`command_class`): the JSON of recordings and of the state a
restart carries names commands by it, and :meth:`Engine.capture <srwbc_viz.sim.engine.Engine.capture>`
asks every registered class, so a command class defined anywhere (a test, a user's script) takes part once
it is imported.

Between processes a command travels in a :class:`Request` with an id, and its answer is an
:class:`Ack` carrying the same id: two identical commands never take each other's answers. A request may
name the session (scenario run) it was made for: the loop refuses it if another session runs by then.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

from srwbc_viz.errors import InvalidParameter, SrwbcError

__all__ = [
    "GHOST",
    "RESET",
    "RESTART",
    "Ack",
    "Command",
    "CommandError",
    "LoopCommand",
    "Request",
    "as_tuples",
    "check_flag",
    "check_name",
    "check_number",
    "check_numbers",
    "check_parameter",
    "check_vector",
    "check_wrench_id",
    "command_class",
    "command_classes",
    "command_from_json",
    "command_to_json",
    "commands_from_bytes",
    "commands_to_bytes",
]

RESTART = "restart"  # a new loop process from the dead one's last published state (sim/supervisor.py)
GHOST = "ghost"  # the ghost robot joining the main robot (Engine.follow)
RESET = "reset"  # Reset: back to the scenario's start
CARRIERS = (RESTART, GHOST, RESET)

MAX_ID_BYTES = 32  # a wrench id, UTF-8 (the telemetry's field)


class CommandError(SrwbcError):
    """A command was rejected; the message says why. Nothing was applied."""


def check_vector(value, size: int, what: str, bound: float | None = None) -> tuple[float, ...]:
    """``size`` finite numbers (of Euclidean norm ≤ ``bound``) as a tuple, or CommandError."""
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise CommandError(f"{what} must be {size} numbers, got {value!r}")
    values = tuple(check_number(v, what) for v in value)
    if len(values) != size:
        raise CommandError(f"{what} must be {size} finite numbers, got {len(values)}")
    if bound is not None and math.sqrt(sum(v * v for v in values)) > bound:
        raise CommandError(f"{what} magnitude must be ≤ {bound:g}, got {math.sqrt(sum(v * v for v in values)):.4g}")
    return values


def check_number(value, what: str, low: float = -math.inf, high: float = math.inf) -> float:
    """A finite real number in [low, high] as a float, or CommandError (NaN, ±inf, not a number)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise CommandError(f"{what} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise CommandError(f"{what} must be a finite number, got {x!r}")
    if not low <= x <= high:
        raise CommandError(f"{what} must be in [{low:g}, {high:g}], got {x:g}")
    return x


def check_numbers(value, what: str, bound: float, depth: int = 2) -> None:
    """A number or (up to ``depth`` levels of) sequences of finite numbers, each |x| ≤ bound."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        check_number(value, what, -bound, bound)
        return
    if depth == 0 or isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise CommandError(f"{what} must be numbers, got {value!r}")
    for v in value:
        check_numbers(v, what, bound, depth - 1)


def check_flag(value, what: str) -> bool:
    if not isinstance(value, bool | int) or value not in (0, 1):
        raise CommandError(f"{what} must be true or false, got {value!r}")
    return bool(value)


def check_name(value, what: str, max_bytes: int = 4096) -> str:
    """A non-empty string (of at most ``max_bytes`` UTF-8 bytes), or CommandError."""
    if not isinstance(value, str) or not value:
        raise CommandError(f"{what} must be a non-empty string, got {value!r}")
    if len(value.encode()) > max_bytes:
        raise CommandError(f"{what} must be at most {max_bytes} bytes, got {len(value.encode())}")
    return value


def check_wrench_id(value) -> str:
    """A wrench's id: a non-empty string of at most MAX_ID_BYTES UTF-8 bytes (the telemetry's field)."""
    if not isinstance(value, str) or not value or len(value.encode()) > MAX_ID_BYTES:
        raise CommandError(f"a wrench needs a non-empty id of at most {MAX_ID_BYTES} bytes, got {value!r}")
    return value


def check_parameter(schema: dict, key: str, value: Any) -> Any:
    """``value`` checked by the controller's parameter schema (:mod:`srwbc_viz.control.params`, the one
    definition of what each parameter allows); its InvalidParameter becomes the CommandError."""
    try:
        return schema[key].validate(value)
    except InvalidParameter as exc:
        raise CommandError(str(exc)) from None


_REGISTRY: dict[str, type[Command]] = {}


@dataclass(frozen=True)
class Command:
    """Base class of every command (see the module's docstring for what a class says).

    Class attributes:
        loop_level: Handled by the realtime loop (:class:`LoopCommand`), not the engine.
        carried_by: The carriers (:data:`RESTART`, :data:`GHOST`, :data:`RESET`) that keep the state this
            class sets or changes, re-created from :meth:`capture` (of this class, or of the class that
            captures that state: ClearTarget changes what SetTarget captures).
    """

    loop_level: ClassVar[bool] = False
    carried_by: ClassVar[frozenset[str]] = frozenset()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        unknown = set(cls.carried_by) - set(CARRIERS)
        if unknown:
            raise SrwbcError(f"{cls.__name__}.carried_by: unknown {sorted(unknown)}; allowed: {', '.join(CARRIERS)}")
        old = _REGISTRY.get(cls.__name__)
        if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
            raise SrwbcError(f"two command classes are named {cls.__name__!r} ({old.__module__}, {cls.__module__})")
        _REGISTRY[cls.__name__] = cls

    def validate(self) -> None:
        """Raise CommandError unless every field is allowed (what can be checked without a running
        simulation: types, finiteness, magnitudes, choices)."""

    def apply(self, engine) -> None:
        """Apply to an :class:`~srwbc_viz.sim.engine.Engine` whose checks of :meth:`validate` passed: first the
        checks that need the running simulation (CommandError, or an SrwbcError the engine turns into one),
        then the change. Called by :meth:`Engine.apply <srwbc_viz.sim.engine.Engine.apply>`, which also
        refuses commands of a diverged simulation."""
        raise CommandError(f"{type(self).__name__} is not an engine command")

    @classmethod
    def capture(cls, engine) -> tuple[Command, ...]:
        """The state this class sets, of ``engine`` now, as commands that re-create it after a reset (only
        asked of a class whose ``carried_by`` is not empty)."""
        return ()

    def run(self, runner) -> None:
        """How the loop's :class:`~srwbc_viz.sim.runner.Runner` takes it: an engine command goes to the
        engine (and the ghost), into the session's log."""
        runner.apply_to_engine(self)

    def answer(self, loop, request_id: int):
        """A reply the loop process sends instead of an Ack (None: the command runs and is acknowledged)."""
        return None

    @classmethod
    def from_fields(cls, fields: dict) -> Command:
        """The command of its JSON fields (:func:`command_from_json`); a class whose fields changed reads its
        older forms here."""
        return cls(**fields)


@dataclass(frozen=True)
class LoopCommand(Command):
    """A command of the realtime loop (pause, speed, scenario, ...): ``run(runner)`` says what it does."""

    loop_level: ClassVar[bool] = True

    def run(self, runner) -> None:
        """Nothing by default (the loop answers it: :meth:`answer`)."""


def command_class(name: str) -> type[Command] | None:
    """The command class registered under ``name`` (its class name), or None."""
    return _REGISTRY.get(name)


def command_classes() -> tuple[type[Command], ...]:
    """Every registered command class, in the order they were defined."""
    return tuple(_REGISTRY.values())


def as_tuples(value) -> tuple:
    """A (nested) tuple of floats of an array (commands cross processes as plain data)."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    return tuple(as_tuples(row) for row in arr) if arr.ndim > 1 else tuple(float(x) for x in arr)


def _plain(value):
    """JSON-ready: a command as [type, fields], tuples as lists (floats keep every bit: JSON writes repr)."""
    if isinstance(value, Command):
        return command_to_json(value)
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def command_to_json(cmd: Command) -> list:
    """[type name, fields] of a command (tuples become lists, nested commands the same form)."""
    return [type(cmd).__name__, {f.name: _plain(getattr(cmd, f.name)) for f in dataclasses.fields(cmd)}]


def _from_plain(value):
    if isinstance(value, list):
        if len(value) == 2 and isinstance(value[0], str) and isinstance(value[1], dict):
            return command_from_json(value)  # a nested command (a restored state's)
        return tuple(_from_plain(v) for v in value)
    return value


def command_from_json(item, loop: bool = False) -> Command:
    """The command of :func:`command_to_json` (engine commands only; with ``loop`` also the loop's, as a client
    of the server's command endpoint sends them); SrwbcError for an unknown type."""
    name, fields = item
    cls = command_class(name) if isinstance(name, str) else None
    if cls is None or (cls.loop_level and not loop):
        raise SrwbcError(f"a recording holds a command of unknown type {name!r}")
    return cls.from_fields({k: _from_plain(v) for k, v in fields.items()})


def commands_to_bytes(commands) -> bytes:
    """Compact UTF-8 JSON of a sequence of commands."""
    return json.dumps([command_to_json(c) for c in commands], separators=(",", ":")).encode()


def commands_from_bytes(data: bytes) -> tuple[Command, ...]:
    """The commands of :func:`commands_to_bytes`; CommandError if they cannot be read."""
    try:
        return tuple(command_from_json(item) for item in json.loads(data.decode()))
    except (SrwbcError, TypeError, ValueError) as exc:
        raise CommandError(f"unreadable commands ({exc})") from None


class Request(NamedTuple):
    """A command on its way to the loop process, with the id its :class:`Ack` will carry.

    ``session``: the session (:attr:`SessionInfo.session <srwbc_viz.sim.telemetry.SessionInfo.session>`)
    the command was made for, or None (any). The loop rejects a command for a session that is no longer
    running (a scenario switch or a restart came in between), unless it is a loop-level command (pause,
    speed, scenario, ...), which means the same in any session.
    """

    id: int
    command: Command
    session: str | None = None


class Ack(NamedTuple):
    """The loop's answer to request ``request_id``: accepted (``ok``) or rejected with ``reason``."""

    request_id: int
    ok: bool
    reason: str = ""
