"""One URDF, three consumers: the controller's Pinocchio model, the MuJoCo world, the viewer."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from srwbc_viz.config import STATIC_CONFIG, RobotConfig, load_robot
from srwbc_viz.errors import ConfigError

__all__ = ["RobotModel"]


class RobotModel:
    """A robot built from its :class:`~srwbc_viz.config.RobotConfig`.

    Attributes:
        config: The validated configuration.
        pin_model: Pinocchio model with ``armature`` set from the configuration.
        joint_names: Movable joints in Pinocchio's order (the order of q, q̇ and τ).
        q_home: Home configuration (n,).
    """

    def __init__(self, config: RobotConfig):
        self.config = config
        self.pin_model = pin.buildModelFromUrdf(str(config.urdf))
        model = self.pin_model
        if model.nq != model.nv:
            raise ConfigError(config.source, "robot.urdf", "only revolute and prismatic joints are supported")
        self.joint_names = tuple(model.names[1:])
        self._idx = {name: model.joints[model.getJointId(name)].idx_v for name in self.joint_names}
        for name, value in config.armature.items():
            model.armature[self._idx[name]] = value
        self.q_home = self.q_from(config.home)

    @classmethod
    def load(cls, path: str | Path = STATIC_CONFIG / "robot.toml") -> RobotModel:
        return cls(load_robot(path))

    @property
    def n(self) -> int:
        return self.pin_model.nv

    def index(self, joint: str) -> int:
        """Index of a joint in q (Pinocchio order)."""
        return self._idx[joint]

    def q_from(self, values: Mapping[str, float], base: np.ndarray | None = None) -> np.ndarray:
        """A configuration from joint-name values (others from ``base``, default 0)."""
        q = np.zeros(self.n) if base is None else np.array(base, dtype=float)
        for name, value in values.items():
            q[self._idx[name]] = value
        return q
