r"""Contact quantities (:mod:`srwbc_viz.sim.contact`): how many contacts the robot has, the total contact wrench
on each of its links, the largest contact force, the contact points and forces drawn in the 3D view, and the
free objects' poses.

Self-contacts (two links of the robot touching) are counted, drawn and in ``contact_wrench``, labelled by
``contact_self_count`` and ``contact_self`` (they are internal: the controller does not sense them, see
:mod:`srwbc_viz.sim.contact`).

In log.npz: ``contact_count`` (T), ``contact_self_count`` (T), ``contact_wrench`` (T, b, 6: force [N] and torque
about the link origin [N m], world axes, per link of ``contact_links``), ``contact_max_force`` (T) and
``contact_normal_force`` (T);
in metrics.json ``max_contact_count``, ``max_contact_self_count``, ``max_contact_max_force``.
"""

from __future__ import annotations

import numpy as np

from srwbc_viz.sim.contact import MAX_CONTACTS
from srwbc_viz.sim.quantities import declare

#: Free objects whose poses a frame carries (the scenario's first ones; the others are simulated, not drawn).
MAX_OBJECTS = 16


def _contacts(read):
    """A source of the step's contacts (None before contact was read)."""
    return lambda s: None if s.step.contacts is None else read(s.step.contacts)


def _object_poses(s):
    poses = s.step.objects
    if poses is None:
        return None
    out = np.zeros((MAX_OBJECTS, 7))
    out[:, 3] = 1.0
    k = min(len(poses), MAX_OBJECTS)
    out[:k] = poses[:k]
    return out


declare(
    "contact_count",
    dtype="i8",
    log="contact_count",
    metrics=("max",),
    plot="Contact",
    plot_order=30,
    legend="contacts",
    source=_contacts(lambda c: c.count),
    doc="contacts with the robot on at least one side during the step",
)
declare(
    "contact_self_count",
    dtype="i8",
    log="contact_self_count",
    metrics=("max",),
    plot="Contact",
    legend="self-contacts",
    source=_contacts(lambda c: c.self_count),
    doc="of contact_count, the self-contacts (two of the robot's links; internal, not sensed by the controller)",
)
declare(
    "contact_max_force",
    unit="N",
    resolution=1e-6,
    log="contact_max_force",
    metrics=("max",),
    plot="Contact force",
    plot_order=31,
    legend="largest contact force",
    source=_contacts(lambda c: c.max_force),
    doc="the largest ‖f‖ of one of the robot's contacts [N]",
)
declare(
    "contact_normal_force",
    unit="N",
    resolution=1e-6,
    log="contact_normal_force",
    plot="Contact force",
    legend="Σ normal force",
    source=_contacts(lambda c: c.normal_force),
    doc="the sum of the normal forces of the robot's contacts [N]",
)
declare(
    "contact_wrench",
    shape=("b", 6),
    unit="N",
    log="contact_wrench",
    source=_contacts(lambda c: c.link_wrench),
    fresh=True,  # a fresh record each step with contact, else the reader's shared empty one (never written)
    doc="per link of the robot: total contact force [N] and its torque about the link origin [N m], world axes",
)
declare(
    "contact_link_force",
    shape=("b",),
    unit="N",
    resolution=1e-6,
    plot="Contact force per link",
    plot_order=32,
    frame=True,
    source=_contacts(lambda c: np.linalg.norm(c.link_wrench[:, :3], axis=1)),
    doc="‖total contact force‖ on each link of the robot [N]",
)
declare(
    "contact_points",
    shape=(MAX_CONTACTS, 3),
    unit="m",
    source=_contacts(lambda c: c.points),
    doc="world points of the robot's first contacts (the 3D view's arrows; zeros beyond contact_count) [m]",
)
declare(
    "contact_forces",
    shape=(MAX_CONTACTS, 3),
    unit="N",
    source=_contacts(lambda c: c.forces),
    doc="the contact force on the robot at each of contact_points, world axes [N]",
)
declare(
    "contact_self",
    shape=(MAX_CONTACTS,),
    source=_contacts(lambda c: c.self_contact),
    doc="1 where the contact at contact_points is a self-contact (two of the robot's links), else 0",
)
declare(
    "object_pose",
    shape=(MAX_OBJECTS, 7),
    source=_object_poses,
    doc="the free objects' poses (scenario order): position [m], quaternion (w, x, y, z)",
)
