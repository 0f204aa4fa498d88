"""The paper's controller as a library: no MuJoCo, no viser.

Give it a Pinocchio model, a task hierarchy and a state; get τ and diagnostics back.
"""

from srwbc_viz.control.controller import (
    TRANSITION_MODES,
    Controller,
    ControllerParams,
    Decomposition,
    LevelDiagnostics,
    StepDiagnostics,
    StepResult,
)
from srwbc_viz.control.dynamics import RobotDynamics
from srwbc_viz.control.tasks import (
    FrameTask,
    PlatformPoseTask,
    PostureTask,
    Reference,
    RotationTask,
    Task,
    TranslationTask,
    make_task,
)
from srwbc_viz.control.transform import T_matrix, algorithm1, closed_form_B

__all__ = [
    "TRANSITION_MODES",
    "Controller",
    "ControllerParams",
    "Decomposition",
    "FrameTask",
    "LevelDiagnostics",
    "PlatformPoseTask",
    "PostureTask",
    "Reference",
    "RobotDynamics",
    "RotationTask",
    "StepDiagnostics",
    "StepResult",
    "T_matrix",
    "Task",
    "TranslationTask",
    "algorithm1",
    "closed_form_B",
    "make_task",
]
