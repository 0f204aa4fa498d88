r"""The transition modes: how a singular direction's activation aᵢ(σ) goes from 1 to 0 as σ falls through
the threshold δᵢ. One registry, read by the kernel (its code), the parameter schema and the scenario
loader (the names), the telemetry (the code it publishes), the GUI's picker (the label), the command line
(``--transition`` choices, ``compare``) and the bench (one timing per mode).

Adding a mode: one :class:`TransitionMode` entry in :data:`TRANSITION_MODES` and its branch in
``kernel/decomposition.py: activation`` (the kernel reads the code from here). Nothing else names modes.

This module imports nothing of the package: the kernels read it while ``srwbc_viz.control`` is being
imported, and their compile cache is stamped with its source too (``kernel/jit.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "DEFAULT_TRANSITION",
    "TRANSITIONS",
    "TRANSITION_MODES",
    "TransitionMode",
    "code_of",
    "mode_of_code",
    "name_of_code",
]


@dataclass(frozen=True)
class TransitionMode:
    r"""One transition mode.

    Attributes:
        name: Its name in ``controller.toml`` (``transition = "…"``), commands and the command line.
        code: The code the kernel branches on (``activation``), also published in telemetry frames and
            stored in recordings: never reuse a code for another mode.
        label: What the GUI's picker shows.
        summary: One line for help texts: what aᵢ(σ) is.
    """

    name: str
    code: int
    label: str
    summary: str


#: Every mode, the paper's first.
TRANSITION_MODES: tuple[TransitionMode, ...] = (
    TransitionMode("smooth", 0, "smooth (17)", "the paper's quintic activation (17) over [δ − h, δ]"),
    TransitionMode("hard", 1, "hard truncation", "a = 1 for σ ≥ δ, else 0 (truncated SVD at δ)"),
    TransitionMode("dls", 2, "damped least squares", "a = σ²/(σ² + λ²), λ = δ − h/2"),
)

#: The mode names, in registry order (parameter choices, command-line choices).
TRANSITIONS: tuple[str, ...] = tuple(m.name for m in TRANSITION_MODES)
#: The mode a controller uses unless told otherwise: the paper's (17).
DEFAULT_TRANSITION = TRANSITIONS[0]

_BY_NAME = {m.name: m for m in TRANSITION_MODES}
_BY_CODE = {m.code: m for m in TRANSITION_MODES}
assert len(_BY_NAME) == len(_BY_CODE) == len(TRANSITION_MODES), "transition modes need distinct names and codes"


def code_of(name: str) -> int:
    """The kernel code of mode ``name`` (KeyError for an unknown name: names are validated by the schema)."""
    return _BY_NAME[name].code


def mode_of_code(code: int) -> TransitionMode:
    """The mode published as ``code`` (KeyError for a code no mode has)."""
    return _BY_CODE[int(code)]


def name_of_code(code: int, default: str | None = None) -> str:
    """The name of the mode published as ``code``; ``default`` (None: the first mode's) for a code no mode
    has (a frame of another version)."""
    mode = _BY_CODE.get(int(code))
    return mode.name if mode is not None else (default or DEFAULT_TRANSITION)
