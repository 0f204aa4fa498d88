r"""The world a scenario puts around the robot: ``[[world.object]]`` tables become :class:`WorldObject` s.

Format (one table per object; lengths in metres, world frame)::

    [[world.object]]
    name = "table"                 # unique
    shape = "box"                  # box | sphere | cylinder | capsule | mesh
    size = [0.3, 0.4, 0.02]        # MuJoCo's: box half extents; sphere radius; cylinder and capsule
                                   # radius, half length; mesh: a scale [sx, sy, sz] (default 1)
    file = "meshes/cup.stl"        # mesh only: relative to the scenario file (trimesh reads it)
    position = [0.6, -0.4, 0.5]    # of the object's frame [m]
    rpy = [0, 0, 0]                # or quaternion = [w, x, y, z]
    free = false                   # static (default: part of the world) or a free body
    mass = 1.0                     # free objects only [kg] (inertia from the shape, uniform density)
    friction = 1.0                 # sliding friction coefficient (MuJoCo's, the larger of the pair's)
    rgba = [0.6, 0.45, 0.3, 1.0]

Each error names the object and the key (``world.object.table.size: ...``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srwbc_viz.config import Table
from srwbc_viz.scenario.tables import read_rotation, read_vector

__all__ = ["SHAPES", "WorldObject", "read_objects"]

#: shape → how many size numbers it takes (mesh: a scale).
SHAPES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 3}
DEFAULT_RGBA = (0.62, 0.5, 0.38, 1.0)


@dataclass(frozen=True)
class WorldObject:
    """One object of the world.

    Attributes:
        name: Unique name (its MuJoCo geom, and body if free).
        shape: One of :data:`SHAPES`.
        size: MuJoCo's size of the shape [m] (mesh: the scale of its file's vertices).
        position: World position of its frame [m].
        rotation: World rotation of its frame (3×3, rows).
        free: A free body (moves with the simulation) instead of a static part of the world.
        mass: Of a free object [kg] (0 for a static one).
        friction: Sliding friction coefficient.
        rgba: Colour, 0..1.
        file: A mesh's file (resolved), else None.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...]
    free: bool = False
    mass: float = 0.0
    friction: float = 1.0
    rgba: tuple[float, float, float, float] = DEFAULT_RGBA
    file: Path | None = None

    def vertices(self) -> np.ndarray:
        """A mesh's vertices in the object's frame, scaled (k, 3) [m]."""
        import trimesh

        mesh = trimesh.load(self.file, force="mesh")
        return np.asarray(mesh.vertices, dtype=float) * np.asarray(self.size)


def read_objects(top: Table, source: Path) -> tuple[WorldObject, ...]:
    """[[world.object]] of a scenario file (``top``: its top table; ``source``: the file)."""
    world = top.table("world", {})
    raw = world.raw("object", [])
    world.finish()
    if not isinstance(raw, list):
        raise world.error("object", "expected an array of [[world.object]] tables")
    out: list[WorldObject] = []
    for k, item in enumerate(raw, 1):
        name = item.get("name") if isinstance(item, dict) else None
        if not isinstance(name, str) or not name:
            raise world.error(f"object[{k}].name", "each object needs a name (a non-empty string)")
        if any(o.name == name for o in out):
            raise world.error(f"object.{name}.name", f"two objects are named {name!r}")
        out.append(
            _read_object(Table(item, top.file, f"world.object.{name}", top.schema, "world.object"), name, source)
        )
    return tuple(out)


def _read_object(t: Table, name: str, source: Path) -> WorldObject:
    t.string("name")
    shape = t.string("shape", choices=tuple(SHAPES))
    file = None
    if shape == "mesh":
        file = (source.parent / t.string("file")).resolve()
        if not file.is_file():
            raise t.error("file", f"no mesh file {str(file)!r} (paths are relative to the scenario file)")
        _check_mesh(t, file)
        size = read_vector(t, "size", 3, positive=True)
        size = (1.0, 1.0, 1.0) if size is None else size
    else:
        size = read_vector(t, "size", SHAPES[shape], positive=True)
        if size is None:
            raise t.error("size", f"missing (required): {SHAPES[shape]} numbers > 0 for a {shape} [m]")
    position = read_vector(t, "position", 3)
    if position is None:
        raise t.error("position", "missing (required): [x, y, z] [m], world frame")
    rotation = read_rotation(t)
    free = t.boolean("free", False)
    if free and not t.has("mass"):
        raise t.error("mass", "missing (required): a free object needs its mass, > 0 [kg]")
    if free:
        mass = t.number("mass", check=lambda v: v > 0, allowed="> 0 [kg] (a free object needs its mass)")
    elif t.has("mass"):
        raise t.error("mass", "only a free object has a mass (free = true); a static one is part of the world")
    else:
        mass = 0.0
    friction = t.number("friction")
    rgba = read_vector(t, "rgba", 4)
    if rgba is not None and not all(0.0 <= v <= 1.0 for v in rgba):
        raise t.error("rgba", "expected 4 numbers in 0..1")
    t.finish("of a world object")
    return WorldObject(
        name,
        shape,
        tuple(float(v) for v in size),
        tuple(float(v) for v in position),
        tuple(tuple(float(v) for v in row) for row in (np.eye(3) if rotation is None else rotation)),
        free,
        float(mass),
        float(friction),
        DEFAULT_RGBA if rgba is None else tuple(float(v) for v in rgba),
        file,
    )


def _check_mesh(t: Table, file: Path) -> None:
    """The mesh file reads as a mesh with vertices (one line naming the object's key and the file)."""
    import trimesh

    try:
        mesh = trimesh.load(file, force="mesh")
    except Exception as exc:  # trimesh raises many kinds
        raise t.error("file", f"cannot read {str(file)!r} as a mesh: {exc}") from None
    if len(getattr(mesh, "vertices", ())) < 4:
        raise t.error("file", f"{str(file)!r} has no volume (fewer than 4 vertices)")
