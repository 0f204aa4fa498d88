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
