"""The world around the robot in the 3D view: the scenario's objects (static ones drawn once, free ones posed
from each frame's ``object_pose``) and the robot's contacts as arrows (point and force, a toggle in tab View).

As :class:`~srwbc_viz.viz.scene.RobotScene`: nodes are created when the scenario changes (:meth:`WorldView.set_objects`)
and only posed in :meth:`WorldView.update`, which runs on the thread that owns the scene (inside
``server.atomic()``).
"""

from __future__ import annotations

import numpy as np
import trimesh
import viser

from srwbc_viz.scenario.objects import WorldObject
from srwbc_viz.viz.scene import rotmat_to_wxyz

__all__ = [
    "CONTACT_BASE",
    "CONTACT_COLOR",
    "CONTACT_SCALE",
    "SELF_CONTACT_COLOR",
    "WorldView",
    "object_mesh",
    "scenario_objects",
]

CONTACT_SCALE = 0.004  # [m/N] arrow length per newton of contact force, beyond CONTACT_BASE
CONTACT_BASE = 0.12  # [m] every arrow's least length: it must come out of the object that pushes (a table top)
CONTACT_COLOR = (40, 170, 90)
SELF_CONTACT_COLOR = (170, 60, 200)  # a self-contact's arrows (two of the robot's links): internal, not sensed
MIN_DRAWN_FORCE = 0.05  # [N] a contact with less force is counted, not drawn


def object_mesh(obj: WorldObject) -> trimesh.Trimesh:
    """The object's surface in its own frame (MuJoCo's sizes: half extents, radius, half length)."""
    s = obj.size
    if obj.shape == "box":
        return trimesh.creation.box(extents=2.0 * np.asarray(s))
    if obj.shape == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=s[0])
    if obj.shape == "cylinder":
        return trimesh.creation.cylinder(radius=s[0], height=2.0 * s[1], sections=24)
    if obj.shape == "capsule":
        return trimesh.creation.capsule(radius=s[0], height=2.0 * s[1], count=[16, 16])
    return trimesh.Trimesh(obj.vertices()).convex_hull  # what MuJoCo collides with


def scenario_objects(scenario_file: str) -> tuple[WorldObject, ...]:
    """The objects of a session's scenario file (none for a robot file's free play or no file)."""
    from srwbc_viz.scenario import load_scenario

    return load_scenario(scenario_file).objects if scenario_file else ()


class WorldView:
    """Scene nodes of the world's objects and the contact arrows.

    Args:
        server: The viser server.
    """

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self._objects: list = []
        self._free: list = []  # (slot in object_pose, node)
        self._arrows = server.scene.add_arrows(
            "/contacts",
            points=np.zeros((1, 2, 3)),
            colors=CONTACT_COLOR,
            shaft_radius=0.008,
            head_radius=0.022,
            head_length=0.04,
            visible=False,
        )
        self.arrow_count = 0
        self._last_key: np.ndarray | None = None

    def set_objects(self, objects: tuple[WorldObject, ...]) -> None:
        """Nodes for a scenario's objects (those of the previous one removed)."""
        for node in self._objects:
            node.remove()
        self._objects, self._free = [], []
        slot = 0
        for obj in objects:
            mesh = object_mesh(obj)
            rgba = np.asarray(obj.rgba)
            node = self.server.scene.add_mesh_simple(
                f"/world/{obj.name}",
                vertices=np.asarray(mesh.vertices, dtype=np.float32),
                faces=np.asarray(mesh.faces, dtype=np.uint32),
                color=tuple(int(255 * c) for c in rgba[:3]),
                opacity=float(rgba[3]) if rgba[3] < 1.0 else None,
                position=obj.position,
                wxyz=tuple(rotmat_to_wxyz(np.array(obj.rotation))),
            )
            self._objects.append(node)
            if obj.free:
                self._free.append((slot, node))
                slot += 1
        self._last_key = None

    def update(self, frame: np.ndarray, show_contacts: bool) -> None:
        """Pose the free objects and draw the contacts of a telemetry frame (arrows only if ``show_contacts``)."""
        names = frame.dtype.names
        if "object_pose" in names:
            poses = frame["object_pose"]
            for k, node in self._free:
                if k < len(poses):
                    node.position = poses[k, :3]
                    node.wxyz = poses[k, 3:]
        if "contact_count" not in names:
            return
        count = min(int(frame["contact_count"]), len(frame["contact_points"]))
        points, forces = frame["contact_points"][:count], frame["contact_forces"][:count]
        keep = np.linalg.norm(forces, axis=1) >= MIN_DRAWN_FORCE if count else np.zeros(0, dtype=bool)
        drawn = int(keep.sum()) if show_contacts else 0
        internal = frame["contact_self"][:count][keep] > 0.5 if "contact_self" in names else np.zeros(drawn, dtype=bool)
        key = np.concatenate([[drawn], points[keep].ravel(), forces[keep].ravel(), internal]) if drawn else np.zeros(1)
        if self._last_key is not None and key.shape == self._last_key.shape and np.allclose(key, self._last_key):
            return
        self._last_key = key
        if drawn:
            p, f = points[keep], forces[keep]
            # along the force on the robot, ending at the contact point: it comes out of the object that pushes
            # (an arrow starting at the point would run inside the link it pushes, a hand pressed down: hidden)
            norm = np.linalg.norm(f, axis=1, keepdims=True)
            self._arrows.points = np.stack([p - (CONTACT_BASE + CONTACT_SCALE * norm) * f / norm, p], axis=1)
            colors = np.tile(np.array(CONTACT_COLOR, dtype=np.uint8), (drawn, 1))
            colors[internal] = SELF_CONTACT_COLOR  # a self-contact: the robot's links on each other (not sensed)
            self._arrows.colors = colors
            self._arrows.visible = True
        elif self.arrow_count:
            self._arrows.visible = False
        self.arrow_count = drawn

    def remove(self) -> None:
        for node in self._objects:
            node.remove()
        self._objects, self._free = [], []
        self._arrows.remove()
