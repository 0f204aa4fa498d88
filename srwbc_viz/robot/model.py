"""One URDF, three consumers: the controller's Pinocchio model, the MuJoCo world, the viewer.

All three are built from the cleaned URDF of :func:`srwbc_viz.robot.urdf.read_description` (the user's file is
never edited): the same links, joints, locks, base and mimic couplings everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from srwbc_viz.config import STATIC_CONFIG, RobotConfig, load_robot
from srwbc_viz.control.dynamics import link_frame
from srwbc_viz.errors import ConfigError
from srwbc_viz.robot.meshes import resolve_mesh_path
from srwbc_viz.robot.mujoco_spec import _parse, without_collisions

__all__ = ["RobotModel", "Visual", "mesh_files", "resolve_mesh_path"]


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
        description = config.description
        # mimic joints: Pinocchio's mimic joints (no coordinate of their own, driven by their master)
        try:
            xml = without_collisions(description.pinocchio_xml)  # (they are read by robot/collision.py)
            self.pin_model = pin.buildModelFromXML(xml, mimic=bool(description.mimic))
        except ValueError as exc:  # (Pinocchio's URDF parser: e.g. a mimic joint met before its master)
            raise ConfigError(
                config.urdf,
                "(pinocchio)",
                f"Pinocchio cannot read it: {exc}"
                + ('; try mimic = "lock" in robot.toml' if description.mimic else ""),
            ) from None
        model = self.pin_model
        if model.nq != model.nv:  # (read_description leaves revolute and prismatic joints only)
            raise ConfigError(config.source, "robot.urdf", "only revolute and prismatic joints are supported")
        self.joint_names = tuple(model.names[j] for j in range(1, model.njoints) if model.joints[j].nv > 0)
        self._idx = {name: model.joints[model.getJointId(name)].idx_v for name in self.joint_names}
        for name, value in config.armature.items():
            model.armature[self._idx[name]] = value
        self._carry_limits()
        self.q_home = self.q_from(config.home)
        if config.collision.enabled:  # a bad collision mesh fails here, when the robot is loaded
            from srwbc_viz.robot.collision import collision_shapes

            collision_shapes(self)
        M = pin.crba(model, model.createData(), self.q_home)
        for name in self.joint_names:  # a joint that moves no mass and has no armature: M is singular
            if not M[self._idx[name], self._idx[name]] > 1e-12:
                raise ConfigError(
                    config.source,
                    f"robot.armature.{name}",
                    f"joint {name!r} moves no mass (the links "
                    "below it have no <inertial>): give it an armature, or lock it (lock = [...])",
                )

    def _carry_limits(self) -> None:
        """The Pinocchio model's ranges, velocity and effort limits are robot.toml's (``[robot.joint_limits]``
        with its overrides, :mod:`srwbc_viz.robot.limits`), not the URDF's: the controller's limit levels and
        torque limits read them from the model (``lowerPositionLimit``, ...), so its bands sit where the
        simulation's stops are. A range whose stop is switched off (``position = false``) keeps its numbers
        (the controller still avoids it), an effort switched off (``effort = false``) is inf (unlimited, as the
        engine's torque limits take it); a velocity or effort not given (0) keeps the URDF's, and so does the
        unbounded range of a continuous joint."""
        limits, model = self.config.joint_limits, self.pin_model
        if limits is None:
            return
        for name in self.joint_names:
            lim = limits.joints.get(name)
            if lim is None:
                continue
            k = self._idx[name]  # (nq = nv: idx_q = idx_v)
            if math.isfinite(lim.lower) and math.isfinite(lim.upper):  # (continuous: Pinocchio's ±1e6 kept)
                model.lowerPositionLimit[k], model.upperPositionLimit[k] = lim.lower, lim.upper
            if lim.velocity > 0.0:
                model.velocityLimit[k] = lim.velocity
            if not lim.effort_on:  # (as the engine gives the controller: an unlimited motor)
                model.effortLimit[k] = np.inf
            elif lim.effort > 0.0:
                model.effortLimit[k] = lim.effort

    @classmethod
    def load(cls, path: str | Path = STATIC_CONFIG / "robot.toml") -> RobotModel:
        return cls(load_robot(path))

    @property
    def n(self) -> int:
        return self.pin_model.nv

    def index(self, joint: str) -> int:
        """Index of a joint in q (Pinocchio order)."""
        return self._idx[joint]

    def mujoco_spec(self):
        """MjSpec of the robot alone: bodies, joints (armature and position ranges from the config), composite
        inertias, a site per URDF link (named as the link), visual primitives without contacts, and (collision
        enabled) a collision geom per :class:`~srwbc_viz.robot.collision.CollisionShape` with the excluded
        body pairs (:mod:`srwbc_viz.robot.collision`). The simulation adds floor, light and actuators."""
        from srwbc_viz.robot.mujoco_spec import robot_mujoco_spec

        return robot_mujoco_spec(self)

    def visuals(self) -> list[Visual]:
        """The URDF's visual elements with resolved meshes (for the viewer)."""
        return _robot_visuals(self)

    def bounding_box(
        self, q: np.ndarray | None = None, visuals: list[Visual] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (lower, upper) corners of the box around the robot's visuals at q (default: home) [m]."""
        q = self.q_home if q is None else q
        data = self.pin_model.createData()
        pin.framesForwardKinematics(self.pin_model, data, q)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.5
        points = []
        for v in self.visuals() if visuals is None else visuals:
            T = data.oMf[link_frame(self.pin_model, v.link)].homogeneous @ v.origin
            if v.shape == "mesh":
                local = np.asarray(v.mesh.vertices)
            else:  # the unit shape's box, scaled (cylinder: radius, radius, length; sphere: radius)
                size = {"box": v.scale, "cylinder": v.scale * [2, 2, 1], "sphere": 2 * v.scale}[v.shape]
                local = corners * size
            points.append(local @ T[:3, :3].T + T[:3, 3])
        if not points:
            origin = np.array([data.oMf[k].translation for k in range(len(self.pin_model.frames))])
            return origin.min(axis=0), origin.max(axis=0)
        allp = np.vstack(points)
        return allp.min(axis=0), allp.max(axis=0)

    def q_from(self, values: Mapping[str, float], base: np.ndarray | None = None) -> np.ndarray:
        """A configuration from joint-name values (others from ``base``, default 0)."""
        q = np.zeros(self.n) if base is None else np.array(base, dtype=float)
        for name, value in values.items():
            q[self._idx[name]] = value
        return q


# ------------------------------------------------------------------------------------------ viewer


@dataclass(frozen=True)
class Visual:
    """One visual element of a link, for the viewer.

    Attributes:
        link: URDF link carrying it.
        shape: "box", "cylinder", "sphere" or "mesh".
        scale: Per-axis scale of the unit shape (box: extents; cylinder: radius, radius, length;
            sphere: radius ×3; mesh: the URDF mesh scale).
        origin: Pose in the link frame (4×4).
        rgba: Colour, 0..1.
        mesh: The mesh (shape "mesh" only), loaded with trimesh.
    """

    link: str
    shape: str
    scale: np.ndarray
    origin: np.ndarray
    rgba: np.ndarray
    mesh: object | None = None


def mesh_files(config: RobotConfig) -> list[Path]:
    """Every visual mesh of the robot, resolved (ConfigError naming the first that is not found)."""
    return [resolve_mesh_path(m, config.urdf, config.package_dirs) for m in config.description.meshes]


def _mesh_parts(path: Path, scale: np.ndarray):
    """(rgba or None, trimesh) per material of a mesh file, vertices scaled, in the mesh's frame. A part
    without a colour of its own (STL, say) gets None: the URDF material applies."""
    import trimesh

    try:
        loaded = trimesh.load(str(path))
    except Exception as exc:  # trimesh raises many kinds
        raise ConfigError(path, "(mesh)", f"trimesh cannot read it: {exc}") from None
    if isinstance(loaded, trimesh.Scene):
        items = []
        for node in loaded.graph.nodes_geometry:
            T, geometry = loaded.graph[node]
            mesh = loaded.geometry[geometry].copy()
            mesh.apply_transform(T)
            items.append(mesh)
    else:
        items = [loaded]
    parts = []
    for mesh in items:
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        mesh.apply_transform(np.diag([*scale, 1.0]))
        rgba = None
        if mesh.visual.kind is not None:  # the file's own material or vertex colours
            try:
                rgba = np.asarray(mesh.visual.main_color, dtype=float) / 255.0
            except Exception:
                rgba = None
        parts.append((rgba, trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)))
    return parts


def _robot_visuals(robot: RobotModel) -> list[Visual]:
    import trimesh

    config = robot.config
    urdf = _parse(config)
    materials = {m.name: m for m in urdf.robot.materials}
    out: list[Visual] = []
    merged: dict[tuple[str, tuple[float, ...]], list] = {}  # meshes of one link and colour, in the link frame
    for link in urdf.robot.links:
        for visual in link.visuals:
            origin = visual.origin if visual.origin is not None else np.eye(4)
            material = visual.material
            if material is not None and material.color is None and material.name in materials:
                material = materials[material.name]
            rgba = (
                np.asarray(material.color.rgba, dtype=float)
                if material is not None and material.color is not None
                else np.array([0.7, 0.7, 0.72, 1.0])
            )
            g = visual.geometry
            if g.box is not None:
                out.append(Visual(link.name, "box", np.asarray(g.box.size, dtype=float), origin, rgba))
            elif g.cylinder is not None:
                r, length = g.cylinder.radius, g.cylinder.length
                out.append(Visual(link.name, "cylinder", np.array([r, r, length]), origin, rgba))
            elif g.sphere is not None:
                out.append(Visual(link.name, "sphere", np.full(3, g.sphere.radius), origin, rgba))
            elif g.mesh is not None:
                path = resolve_mesh_path(g.mesh.filename, config.urdf, config.package_dirs)
                scale = np.ones(3) if g.mesh.scale is None else np.broadcast_to(np.asarray(g.mesh.scale, float), (3,))
                for own, mesh in _mesh_parts(path, scale):
                    mesh.apply_transform(origin)
                    colour = tuple(np.round(own if own is not None else rgba, 4))
                    merged.setdefault((link.name, colour), []).append(mesh)
    for (link, colour), meshes in merged.items():
        mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        out.append(Visual(link, "mesh", np.ones(3), np.eye(4), np.array(colour), mesh))
    return out
