r"""Contact as the robot feels it: MuJoCo's contacts of one step, as wrenches on the robot's links and as
their generalized force.

After ``mj_step`` the world's ``data.contact`` holds the contacts found at the step's start state q_k and
``mj_contactForce`` the force each one exerted during the step (the constraint solve of that step). For a
contact between geoms 1 and 2 with frame rows (normal n from 1 to 2, tangents t₁, t₂) and force
f_c = (f_n, f_t1, f_t2) in that frame, the world force on geom 2's body is f = [n t₁ t₂]ᵀ f_c (geom 1's body
gets −f), at the contact point p. Per link (a MuJoCo body of the robot, at its origin o, world axes):

  F_link = Σ f,   T_link = Σ (p − o) × f + τ_c          [N], [N m]

and the generalized force of the contacts on the robot, what they add to τ^ext (n,):

  τ^ext_contact = Σ_contacts Σ_sides J_p(q_k)ᵀ (±f)    (``mj_applyFT`` per side that is the robot's)

which holds over step k, so it enters the energy balance of step k and, through :class:`ContactSensor` (the
latest one known, low-passed as a force sensor is), the sensing of the next control step. Only contacts with
the robot on at least one side count (an object resting on the floor is not the robot's business).

A **self-contact** (both sides the robot's links) is internal: its two wrenches, f on one link and −f on the
other at the same point, are a constraint reaction inside the robot, not an interaction with the world. It
is drawn and counted (``self_count``, ``self_contact``) and part of each link's ``link_wrench`` (what the link
feels), but it is kept out of what the controller senses (``external_wrench``, ``tau``): a controller that
collocates it as an external wrench and compensates it (23e) pushes the links into each other, harder the
harder they press. Its generalized force ``tau_self`` = J₂ᵀf − J₁ᵀf is still a force on the robot's
coordinates, so the energy balance takes it (the engine adds it to the true τ^ext): its power
q̇ᵀτ_self = f·(v₂ − v₁) is the pair's relative work, zero for a rigid contact that does not slide and ≤ 0
(dissipated) in MuJoCo's soft contact, so it puts no net energy in from outside.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["MAX_CONTACTS", "ContactReader", "ContactSensor", "Contacts"]

#: Contact points carried by a frame (the arrows drawn); more are counted and summed, not drawn.
MAX_CONTACTS = 32
_ORIGIN = np.zeros(3)  # a link wrench's point: the link frame's origin


@dataclass(slots=True)
class Contacts:
    r"""The robot's contacts during one step.

    Attributes:
        count: Contacts with the robot on one side at least (self-contacts included).
        link_wrench: (b, 6) per robot link (``ContactReader.links``): force [N] and torque about the link
            origin [N m], world axes, of all its contacts (self-contacts included).
        tau: (n,) the generalized force of the contacts with the world (self-contacts excluded), Pinocchio
            order [N m or N].
        points: (MAX_CONTACTS, 3) world points of the first contacts [m] (zeros beyond ``count``).
        forces: (MAX_CONTACTS, 3) the force on the robot's side there [N] (robot–robot: on geom 2's link).
        max_force: The largest ‖f‖ of one contact [N].
        normal_force: Σ of the contacts' normal forces f_n [N].
        self_count: Of ``count``, the self-contacts (both sides the robot's links).
        self_contact: (MAX_CONTACTS,) 1.0 where the drawn contact is a self-contact, else 0.0.
        external_wrench: (b, 6) as ``link_wrench``, of the contacts with the world only (what is sensed).
        tau_self: (n,) the self-contacts' generalized force Σ (J₂ᵀ f − J₁ᵀ f) [N m or N] (internal: not
            sensed; in the energy balance).
    """

    count: int
    link_wrench: np.ndarray
    tau: np.ndarray
    points: np.ndarray
    forces: np.ndarray
    max_force: float
    normal_force: float
    self_count: int
    self_contact: np.ndarray
    external_wrench: np.ndarray
    tau_self: np.ndarray


class ContactReader:
    """Reads the robot's contacts from a :class:`~srwbc_viz.sim.world.World` after each step.

    Args:
        world: The world (its model, data, robot bodies and the Pinocchio-order dof addresses).
    """

    def __init__(self, world):
        self.world = world
        m = world.model
        self.body_ids = np.asarray(world.robot_bodies, dtype=np.int64)
        self.links = tuple(m.body(int(b)).name for b in self.body_ids)
        self._slot = {int(b): k for k, b in enumerate(self.body_ids)}
        self._f6 = np.zeros(6)
        self._qfrc = np.zeros(m.nv)
        self._qfrc_self = np.zeros(m.nv)
        self.none = self._empty()

    def _empty(self) -> Contacts:
        n, b = len(self.world.v_mj), len(self.body_ids)
        z = np.zeros((MAX_CONTACTS, 3))
        return Contacts(
            0,
            np.zeros((b, 6)),
            np.zeros(n),
            z,
            z.copy(),
            0.0,
            0.0,
            0,
            np.zeros(MAX_CONTACTS),
            np.zeros((b, 6)),
            np.zeros(n),
        )

    def read(self) -> Contacts:
        """The contacts of the step just taken (a fresh record; :attr:`none`, shared, when there are none)."""
        m, d = self.world.model, self.world.data
        if d.ncon == 0:
            return self.none
        slot = self._slot
        out = None
        qfrc, qfrc_self, f6 = self._qfrc, self._qfrc_self, self._f6
        count, fmax, fnormal, nself = 0, 0.0, 0.0, 0
        for i in range(d.ncon):
            c = d.contact[i]
            if c.exclude != 0 or c.efc_address < 0:  # excluded or not active in the solver
                continue
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            s1, s2 = slot.get(b1), slot.get(b2)
            if s1 is None and s2 is None:
                continue
            if out is None:
                out = self._empty()
                qfrc[:] = 0.0
                qfrc_self[:] = 0.0
            internal = s1 is not None and s2 is not None  # a self-contact: sensed by no one (module docstring)
            mujoco.mj_contactForce(m, d, i, f6)
            frame = c.frame.reshape(3, 3)
            f = frame.T @ f6[:3]  # on body 2
            tc = frame.T @ f6[3:]
            p = c.pos.copy()
            for s, b, sign in ((s2, b2, 1.0), (s1, b1, -1.0)):
                if s is None:
                    continue
                fs, ts = sign * f, sign * tc
                r = p - d.xpos[b]
                w = (  # (p − o) × f + τ_c, written out: np.cross costs ~10 µs
                    fs[0], fs[1], fs[2],
                    r[1] * fs[2] - r[2] * fs[1] + ts[0],
                    r[2] * fs[0] - r[0] * fs[2] + ts[1],
                    r[0] * fs[1] - r[1] * fs[0] + ts[2],
                )  # fmt: skip
                out.link_wrench[s] += w
                if not internal:
                    out.external_wrench[s] += w
                mujoco.mj_applyFT(m, d, fs, ts, p, b, qfrc_self if internal else qfrc)
            if count < MAX_CONTACTS:
                out.points[count] = p
                out.forces[count] = f if s2 is not None else -f
                out.self_contact[count] = float(internal)
            nself += internal
            count += 1
            fmax = max(fmax, float(np.linalg.norm(f)))
            fnormal += float(f6[0])
        if out is None:
            return self.none
        out.count, out.max_force, out.normal_force, out.self_count = count, fmax, fnormal, nself
        out.tau = qfrc[self.world.v_mj].copy()
        if nself:
            out.tau_self = qfrc_self[self.world.v_mj].copy()
        return out


class ContactSensor:
    r"""The contacts as the controller senses them: each link's wrench of its contacts with the world and their
    τ^ext (self-contacts are internal, not sensed: see the module) through a first-order low-pass of time
    constant ``time_constant`` [s], as a force–torque sensor's filter:

      s_{k+1} = s_k + α (c_k − s_k),   α = dt / (T + dt)

    Why a filter even for "ideal" sensing: a contact force is a constraint reaction that answers the very
    torque the controller applies, and the controller can know it one step late at best. Compensating the
    last step's force exactly (unit gain, one step of delay) is a loop at the edge of stability: the contact
    force alternates between two values every step (measured on the default robot pressing a table: ±68 N of
    friction from step to step around the right mean). A filter with T = 2 ms (α = 1/3, the Nyquist gain
    α/(2 − α) = 0.2) removes that and leaves the steady force as it is.

    Args:
        reader: The world's :class:`ContactReader` (its links and dimensions).
        dt: The control period [s].
        time_constant: T [s] (0: the last step's contacts unfiltered).
    """

    def __init__(self, reader: ContactReader, dt: float, time_constant: float = 2e-3):
        self.links = reader.links
        self.alpha = dt / (time_constant + dt)
        n, b = len(reader.none.tau), len(reader.links)
        self.tau = np.zeros(n)
        self.wrench = np.zeros((b, 6))
        self.active = False  # whether anything is sensed (False: both are exactly zero)

    def reset(self) -> None:
        self.tau[:] = 0.0
        self.wrench[:] = 0.0
        self.active = False

    def update(self, contacts: Contacts) -> None:
        """Filter in the contacts of the step just taken (those with the world)."""
        external = contacts.count - contacts.self_count
        if not external and not self.active:
            return
        a = self.alpha
        self.tau += a * (contacts.tau - self.tau)
        self.wrench += a * (contacts.external_wrench - self.wrench)
        if not external and np.abs(self.wrench).max() < 1e-9:  # decayed: exactly zero again
            self.reset()
        else:
            self.active = True

    def sensed(self, tau_ext: np.ndarray | None, wrenches: list | None) -> tuple[np.ndarray | None, list | None]:
        """The sensing of a control step with the contacts added: τ^ext + Σ Jᵀf (the filtered one), and each
        touching link's filtered wrench (force and torque about its origin) after ``wrenches``, as
        :class:`~srwbc_viz.control.AppliedWrench` s to collocate. Unchanged when nothing is sensed."""
        if not self.active:
            return tau_ext, wrenches
        from srwbc_viz.control import AppliedWrench

        tau = self.tau.copy() if tau_ext is None else tau_ext + self.tau
        touching = [
            AppliedWrench(link, _ORIGIN, wrench[:3].copy(), wrench[3:].copy())
            for link, wrench in zip(self.links, self.wrench, strict=True)
            if wrench.any()
        ]
        return tau, (wrenches or []) + touching

    def copy_from(self, other: ContactSensor) -> None:
        self.tau[:], self.wrench[:], self.active = other.tau, other.wrench, other.active
