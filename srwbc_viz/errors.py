"""The project's exceptions: one base class, messages that say what is allowed."""

from __future__ import annotations

from pathlib import Path


class SrwbcError(Exception):
    """Base class of every error srwbc_viz raises on purpose."""


class ConfigError(SrwbcError):
    """A configuration value is wrong: names the file, the key and what is allowed.

    Attributes:
        file: The TOML (or URDF) file the value came from.
        key: Dotted key inside the file, e.g. ``task[2].stiffness``.
        reason: What is wrong and what would be accepted.
    """

    def __init__(self, file: str | Path, key: str, reason: str):
        self.file = str(file)
        self.key = key
        self.reason = reason
        super().__init__(f"{self.file}: {key}: {reason}")


class InvalidTask(SrwbcError):
    """A task definition does not fit the robot model (unknown frame or joint, wrong dimension)."""


class InvalidParameter(SrwbcError):
    """A parameter value is not allowed: names the key, says why and what is allowed.

    Raised by the validated types of :mod:`srwbc_viz.control` (one validation for a value from a TOML
    file, a GUI widget or a script); the loaders add the file (:class:`ConfigError`), the engine turns it
    into a rejected command.

    Attributes:
        key: The parameter, e.g. ``max_reflected_inertia`` or ``stiffness.nose``.
        reason: What is wrong and what would be accepted.
        context: Whose parameter it is, e.g. ``task 'right_tcp_position'`` (may be empty).
    """

    def __init__(self, key: str, reason: str, context: str = ""):
        self.key = key
        self.reason = reason
        self.context = context
        super().__init__(f"{context}: {key}: {reason}" if context else f"{key}: {reason}")

    def within(self, context: str, prefix: str = "") -> InvalidParameter:
        """The same error attributed to ``context``, its key under ``prefix`` (e.g. ``stiffness``)."""
        return InvalidParameter(f"{prefix}.{self.key}" if prefix else self.key, self.reason, context)
