r"""One simulation: MuJoCo world + controller + platform admittance + wrenches + scenario.

Each :meth:`Engine.step` is one 1 ms control period:

1. scenario events due now are applied (as commands);
2. references: q_ref(t) of the scenario and its forward kinematics (task targets set by commands
   override the trajectory for their task);
3. sensing (Assumption 3): the active wrenches give τ^ext = Σ Jᵀ wrench (applied exactly to
   MuJoCo), plus the contacts' generalized force of the last step (``sim/contact.py``: the latest a
   sensor can know), and the controller collocates each wrench, and each link's total contact wrench, to
   its tasks (each task kind says how: see ``Task.collocate``). With ``sensing="observer"`` the controller
   gets τ^ext from a momentum observer instead, which sees the contacts as any external force (the
   collocated forces stand for wrist/platform force–torque sensors);
4. ``Controller.step`` gives τ;
5. admittance interface of the platform: the platform rows of the whole-body forward dynamics
   q̈ = M⁻¹(τ + τ^ext − C q̇ − g) driven by the controller's virtual forces are integrated to a
   desired platform velocity, which MuJoCo's velocity servos track (with ``[platform]
   servo_force_feedforward`` the command adds τ_p/k_v: the servo applies the admittance's force at once);
6. ``mj_step``; the contacts of the step are read (their τ^ext enters the energy balance of this step
   and the sensing of the next); divergence (NaN/inf, torque or velocity beyond the robot's limits) is recorded
   in :attr:`Engine.diverged` and the engine refuses to step until :meth:`reset`.

:meth:`Engine.snapshot` is what the engine publishes: a typed record of the state, the last step's
diagnostics, the settings and the poses to draw, which the telemetry packs without looking into the
controller.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np

from srwbc_viz.control import AppliedWrench, Controller, RobotDynamics
from srwbc_viz.errors import SrwbcError
from srwbc_viz.robot.model import RobotModel
from srwbc_viz.robot.self_collision import controller_geometry
from srwbc_viz.scenario import Scenario
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.contact import ContactReader, ContactSensor
from srwbc_viz.sim.energy import EnergyMonitor
from srwbc_viz.sim.limits import LimitMonitor
from srwbc_viz.sim.objects import check_clear_of_robot
from srwbc_viz.sim.observer import MomentumObserver
from srwbc_viz.sim.snapshot import Snapshot, StepRecord
from srwbc_viz.sim.world import Spring, World, Wrench

__all__ = ["SENSING_MODES", "Engine", "MomentumObserver", "Snapshot", "StepRecord"]

SENSING_MODES = ("ideal", "observer")


@nb.njit(cache=True, nogil=True)
def _abs_max(x):  # pragma: no cover - compiled
    """max |xₖ| over the finite entries, and whether all entries are finite."""
    finite = True
    largest = 0.0
    for v in x:
        if not math.isfinite(v):
            finite = False
        elif abs(v) > largest:
            largest = abs(v)
    return largest, finite


@nb.njit(cache=True, nogil=True)
def _step_checks(tau, upper_idx, tau_prev, qvel, qpos):  # pragma: no cover - compiled
    """‖τ_upper − τ_prev‖ (and τ_prev ← τ_upper), max |τ|, max |q̇|, and whether all are finite."""
    rate = 0.0
    for k in range(upper_idx.shape[0]):
        x = tau[upper_idx[k]]
        rate += (x - tau_prev[k]) ** 2
        tau_prev[k] = x
    tau_max, tau_finite = _abs_max(tau)
    dq_max, dq_finite = _abs_max(qvel)
    _, q_finite = _abs_max(qpos)
    return math.sqrt(rate), tau_max, dq_max, tau_finite and dq_finite and q_finite


class Engine:
    """The simulation of one scenario.

    Args:
        scenario: The validated scenario.
        sensing: "ideal" (τ^ext from the applied wrenches) or "observer" (momentum observer).
    """

    def __init__(self, scenario: Scenario, sensing: str = "ideal"):
        if sensing not in SENSING_MODES:
            raise SrwbcError(f"sensing must be one of {', '.join(SENSING_MODES)}, got {sensing!r}")
        self.scenario = scenario
        self.sensing = sensing
        self.robot = RobotModel(scenario.robot)
        self.world = World(self.robot, scenario.objects)
        self.dt = self.world.model.opt.timestep
        self.n = self.robot.n
        self.trajectory = scenario.trajectory(self.robot.joint_names, self.robot.q_home)
        if scenario.objects:  # refused before the run starts, as `check` would
            q0 = self.trajectory(0.0)[0] + scenario.initial_offset(self.robot.joint_names)
            check_clear_of_robot(self.world, q0, scenario.source)
        self.contact_reader = ContactReader(self.world)
        self.contact_sensor = ContactSensor(self.contact_reader, self.dt)
        self.observer = MomentumObserver(self.robot.pin_model, dt=self.dt)
        self.limit_monitor = LimitMonitor(
            self.robot.config.joint_limits, self.robot.joint_names, self.world.torque_joints, self.dt
        )
        self.platform_idx = self.world.platform_idx
        self.upper_idx = self.world.torque_idx
        self._servo_kv = np.asarray(scenario.robot.servo_velocity_gain, dtype=float)
        self._servo_kp = scenario.robot.servo_position_gain
        self._servo_ff = scenario.robot.servo_force_feedforward
        self._no_platform = np.zeros(0)
        self.diverged: str | None = None
        self.state_version = 0  # counts changes of the state a restart keeps (the loop re-writes it then)
        self.reset()
        frames = self.controller.hierarchy.frames
        self._pose_dyn = RobotDynamics(self.robot.pin_model, frames)  # poses for snapshots
        self.anchors = tuple(dict.fromkeys(t.anchor for t in self.controller.tasks if t.anchor is not None))

    # ------------------------------------------------------------------------------- lifecycle
    def reset(self, carry: tuple[C.Command, ...] = ()) -> None:
        """The scenario's initial state; controller, wrenches, targets and events as at the start, then the
        commands ``carry`` applied (what :class:`~srwbc_viz.sim.commands.Reset` keeps)."""
        q_ref, dq_ref, _ = self.trajectory(0.0)
        q0 = q_ref + self.scenario.initial_offset(self.robot.joint_names)
        self._start(q0, dq_ref, 0.0, list(self.scenario.events), carry)

    def restore(self, state: C.RestoreState) -> None:
        """The scenario at time ``state.t`` in the state ``state`` (see
        :class:`~srwbc_viz.sim.commands.RestoreState`): trajectory and pending events from ``t`` on, the
        joint state, then its commands after a reset; no fades in progress.

        Everything is checked before anything changes: on CommandError the engine is as it was.
        """
        state.validate()
        q, dq = np.array(state.q, dtype=float), np.array(state.dq, dtype=float)
        for what, values in (("q", q), ("q̇", dq)):
            if len(values) != self.n:
                raise C.CommandError(f"a restored {what} needs {self.n} values (this scenario's), got {len(values)}")
        t = float(state.t)
        self._start(q, dq, t, [e for e in self.scenario.events if e.t > t + 1e-9], state.commands)

    def _efforts(self) -> dict[str, float]:
        """The controller's torque limits are the simulation's motors: each joint's effort as robot.toml
        enforces it (its overrides; inf where ``effort = false`` or none)."""
        limits = self.robot.config.joint_limits
        return {j: (limits[j].effort if limits[j].effort_limited else np.inf) for j in self.robot.joint_names}

    def _start(self, q, dq, t: float, events: list, commands) -> None:
        """A fresh controller, no targets, wrenches or springs, ``commands`` applied, then the joint state
        (q, q̇) at time t with ``events`` pending. If a command is refused, every attribute of the engine is
        put back (commands change the engine through its attributes and the fresh controller; the world is
        set only after all of them were applied) and its CommandError raised."""
        saved = dict(self.__dict__)
        try:
            cfg = self.scenario.controller
            self.controller = Controller.from_config(
                self.robot.pin_model, cfg, self._efforts(), geometry=controller_geometry(self.robot, cfg.tasks)
            )
            self.targets: dict[str, np.ndarray] = {}
            self.wrenches: dict[str, Wrench] = {}
            self.springs: dict[str, Spring] = {}
            self.command_state: dict[str, object] = {}  # what a command class keeps that the engine has no field for
            self._refs_static = False
            self._paths = self._target_paths()
            for cmd in commands:
                self._run(cmd)
            if commands:
                self.controller.schedule.finish()  # as it was, without fading there again
        except C.CommandError:
            self.__dict__.clear()
            self.__dict__.update(saved)
            raise
        self._paths_end = max((w[-1].t for w in self.scenario.targets.values()), default=0.0)
        self.world.set_state(q, dq, t)
        self.t = self.world.time
        self._events = events
        self.skipped_events: list[str] = []  # scenario events that could not be applied (and why)
        self.q_adm = q[self.platform_idx].copy()
        self.v_adm = dq[self.platform_idx].copy()
        self._tau_applied = np.zeros(self.n)
        self.contacts = self.contact_reader.none  # of the last step
        self.contact_sensor.reset()
        self.observer.reset(q, dq)
        self.diverged: str | None = None
        self.last: StepRecord | None = None
        self.tau_prev: np.ndarray | None = None
        self.tau_rate = 0.0
        self._had_wrenches = True
        self.energy = EnergyMonitor(self.controller, self.dt)
        self.limit_monitor.reset()
        self.state_version += 1

    def warm_up(self) -> None:
        """Two steps, then :meth:`reset`: numba compiles (about 30 s on a fresh install) or loads from its
        cache everything a step uses before a realtime run, not in its first tick."""
        self.step()
        self.step()
        self.reset()

    # -------------------------------------------------------------------------------- commands
    #: What a diverged engine still accepts (anything else waits for a reset).
    AFTER_DIVERGENCE = (C.Reset, C.RestoreState, C.ClearWrench)

    def refuse_if_diverged(self) -> None:
        """CommandError if the simulation diverged: only a reset or a restored state brings it back."""
        if self.diverged:
            raise C.CommandError(f"the simulation diverged ({self.diverged}); reset it first")

    def apply(self, cmd: C.Command) -> None:
        """Validate and apply a command; raises CommandError (and changes nothing) when invalid.

        First the command's own checks (:meth:`Command.validate <srwbc_viz.sim.commands.Command.validate>`:
        types, NaN/inf, magnitudes, parameters by their schema), then whether the simulation diverged, then
        the command's :meth:`~srwbc_viz.sim.commands.Command.apply` (which checks what needs this simulation:
        the task or link exists, the shape fits the task). Values are validated where they are defined (the
        controller's parameter schema, the task's reference checks); their errors come back as the command's
        rejection, with the same words. Each command whose state a restart keeps counts in
        :attr:`state_version` (so does each reset and restore).
        """
        if not isinstance(cmd, C.Command):
            raise C.CommandError(f"not a command: {cmd!r}")
        self._run(cmd, check=True)
        self.energy.mark(self.t, cmd)

    def _run(self, cmd: C.Command, check: bool = False) -> None:
        """A command's change, with its own checks and whether the simulation diverged first if ``check``
        (the commands of a restored state were checked with it, and run after the reset that ends a
        divergence); other errors of the values become the command's CommandError."""
        try:
            if check:
                cmd.validate()
                if not isinstance(cmd, self.AFTER_DIVERGENCE):
                    self.refuse_if_diverged()
            cmd.apply(self)
        except C.CommandError:
            raise
        except (SrwbcError, TypeError, ValueError) as exc:
            raise C.CommandError(str(exc)) from None
        if C.RESTART in cmd.carried_by:
            self.state_version += 1

    def capture(self, carrier: str, without: str | None = None) -> tuple[C.Command, ...]:
        """The engine's state that ``carrier`` (:data:`~srwbc_viz.sim.commands.RESTART`, ``GHOST``,
        ``RESET``) keeps, as commands that re-create it after a reset: every command class that the carrier
        carries (and ``without`` does not), in the order the classes were defined."""
        return tuple(
            cmd
            for cls in C.command_classes()
            if carrier in cls.carried_by and (without is None or without not in cls.carried_by)
            for cmd in cls.capture(self)
        )

    def restore_state(self, speed: float = 1.0, paused: bool = False) -> C.RestoreState:
        """The state a restart of the loop process keeps, now (a :class:`~srwbc_viz.sim.commands.RestoreState`)."""
        q, dq = self.world.state()
        return C.RestoreState.of(self.t, q, dq, self.capture(C.RESTART), speed, paused)

    def references_changed(self) -> None:
        """The references are set from the trajectory again at the next step (a target was cleared)."""
        self._refs_static = False

    def wrench_ids(self) -> list[str]:
        return list(self.wrenches) + list(self.springs)

    # ------------------------------------------------------------------------------------ step
    def _target_paths(self) -> dict[int, object]:
        """Per level with Cartesian waypoints in the scenario: its C² path from its pose at t = 0."""
        ctrl = self.controller
        if not self.scenario.targets:
            return {}
        ctrl.set_references_from_configuration(*self.trajectory(0.0))
        paths = {}
        for name, waypoints in self.scenario.targets.items():
            i = ctrl.index(name)
            task = ctrl.tasks[i]
            start = ctrl.reference(i).position
            p, R = task.target_pose(start, np.zeros(3), np.eye(3))
            times, refs = [0.0], [start]
            for w in waypoints:
                p = np.asarray(w.position) if w.position is not None else p
                R = np.asarray(w.rotation) if w.rotation is not None else R
                ref = task.reference_from_pose(p, R)
                times.append(w.t)
                refs.append(ref)
                p, R = task.target_pose(ref, p, R)
            paths[i] = task.reference_path(times, refs)
        return paths

    def _references(self, t: float) -> None:
        """Task references: forward kinematics of q_ref(t), the scenario's Cartesian paths, then the
        commanded targets."""
        ctrl = self.controller
        if not self._refs_static:  # once q_ref and the paths are constant for good, references are set once
            ctrl.set_references_from_configuration(*self.trajectory(t))
            for i, path in self._paths.items():
                ctrl.set_reference(i, *path(t), validate=False)
            self._refs_static = self.trajectory.static(t) and t >= self._paths_end
        for name, position in self.targets.items():
            ctrl.set_reference(ctrl.index(name), position, validate=False)

    def _active_wrenches(self, dq: np.ndarray) -> list[tuple[str, Wrench]]:
        out = list(self.wrenches.items())
        for wid, s in self.springs.items():
            p = self.world.point_world(s.link, s.point)
            J = self.world.site_jacobian(s.link)
            _o, R = self.world.link_pose(s.link)
            v = J[:3] @ dq + np.cross(J[3:] @ dq, R @ s.point)
            f = s.stiffness * (s.target - p) - s.damping * v
            norm = float(np.linalg.norm(f))
            if norm > C.MAX_FORCE:
                f *= C.MAX_FORCE / norm
            out.append((wid, Wrench(s.link, tuple(s.point), tuple(f), (0.0, 0.0, 0.0))))
        return out

    def step(self) -> StepRecord:
        """Advance the simulation by one control period."""
        if self.diverged:
            raise SrwbcError(f"simulation diverged ({self.diverged}); reset it first")
        t = self.t
        while self._events and self._events[0].t <= t + 1e-9:
            event = self._events.pop(0)
            try:
                self.apply(event.command)
            except C.CommandError as exc:  # e.g. clearing a wrench a person already cleared
                self.skipped_events.append(f"t = {event.t:g} s: {exc}")
        q, dq = self.world.state()
        if self.sensing == "observer":
            self.observer.update(q, dq, self._tau_applied)
        self._references(t)
        wrenches = self._active_wrenches(dq) if (self.wrenches or self.springs) else []
        applied = None
        tau_ext = None
        if wrenches or self._had_wrenches:
            tau_ext = self.world.apply_wrenches([w for _, w in wrenches])
            applied = [
                AppliedWrench(w.link, np.asarray(w.point), np.asarray(w.force), np.asarray(w.torque))
                for _, w in wrenches
            ]
            self._had_wrenches = bool(wrenches)
        tau_ext_sensed, applied = self.contact_sensor.sensed(tau_ext, applied)  # the contacts up to the last step
        if self.sensing == "observer":
            tau_ext_sensed = self.observer.r.copy()
        t0 = time.perf_counter()
        tau, diag = self.controller.step(q, dq, t, tau_ext=tau_ext_sensed, wrenches=applied)
        controller_us = (time.perf_counter() - t0) * 1e6
        if tau_ext is None:
            tau_ext = np.zeros(self.n)
        # admittance interface: the model's platform acceleration under the virtual forces
        pidx = self.platform_idx
        v_cmd = self._no_platform
        if len(pidx):
            ddq = self.controller.forward_dynamics(tau, tau_ext_sensed)
            self.v_adm += ddq[pidx] * self.dt
            self.q_adm += self.v_adm * self.dt
            v_cmd = self.v_adm + self._servo_kp * (self.q_adm - q[pidx])
            if self._servo_ff:  # the force the admittance's dynamics assumed, through the servo's gain
                v_cmd = v_cmd + tau[pidx] / self._servo_kv
        self.world.step(tau, v_cmd)
        self.t = self.world.time
        self.contacts = contacts = self.contact_reader.read()
        self.contact_sensor.update(contacts)
        if contacts.count:  # the true τ^ext of this step: the wrenches' and the contacts'
            tau_ext = tau_ext + contacts.tau
        self.energy.update(t, dq, tau_ext)
        applied = self.world.applied_torque()  # the motors' τ, clipped to their efforts
        self.limit_monitor.update(q, dq, tau)
        if self.sensing == "observer":  # actuation that acted during the step (implicit servo: kv (v_cmd − v_new))
            self._tau_applied = np.zeros(self.n)
            self._tau_applied[self.upper_idx] = applied[self.upper_idx]
            if len(pidx):
                self._tau_applied[pidx] = self._servo_kv * (v_cmd - self.world.data.qvel[self.world.v_mj[pidx]])
        first = self.tau_prev is None
        if first:
            self.tau_prev = np.zeros(len(self.upper_idx))
        rate, tau_max, dq_max, finite = _step_checks(
            tau, self.upper_idx, self.tau_prev, self.world.data.qvel, self.world.data.qpos
        )
        if not first:
            self.tau_rate = rate / self.dt
        points = (
            tuple(
                (wid, self.world.point_world(w.link, w.point), np.asarray(w.force), np.asarray(w.torque))
                for wid, w in wrenches
            )
            if wrenches
            else ()
        )
        objects = self.world.object_poses() if self.world.free_bodies else None
        self.last = StepRecord(
            t, q, dq, tau, diag, diag.external_force, tau_ext, points, controller_us, applied, contacts, objects
        )
        self._check(tau, tau_max, dq_max, finite)
        return self.last

    def _check(self, tau: np.ndarray, tau_max: float, dq_max: float, finite: bool) -> None:
        cfg = self.robot.config
        if not finite:
            self.diverged = f"non-finite state or torque at t = {self.t:.3f} s"
        elif tau_max > cfg.max_torque:
            k = int(np.argmax(np.abs(tau)))
            self.diverged = (
                f"torque of {self.robot.joint_names[k]} is {tau[k]:.4g}, beyond the limit "
                f"±{cfg.max_torque:g} at t = {self.t:.3f} s"
            )
        elif dq_max > cfg.max_velocity:
            _q, dqp = self.world.state()
            k = int(np.argmax(np.abs(dqp)))
            joint = self.robot.joint_names[k]
            self.diverged = (
                f"velocity of {joint} is {dqp[k]:.4g}, beyond the limit ±{cfg.max_velocity:g} at "
                f"t = {self.t:.3f} s{self._armature_hint(joint)}"
            )
        if self.diverged and self.t < 1.0 and "velocity" not in self.diverged:
            self.diverged += self._armature_hint()

    def _armature_hint(self, joint: str | None = None) -> str:
        """Why a run diverges at once, if the reason is the damping at 1 ms (srwbc_viz.robot.stability)."""
        from srwbc_viz.robot.stability import needed_armature

        try:
            need = needed_armature(self.robot, [t.spec for t in self.controller.tasks], self.robot.q_home, self.dt)
        except Exception:  # the hint must never hide the divergence itself
            return ""
        short = {j: v for j, v in need.items() if v > self.robot.config.armature.get(j, 0.0) * (1 + 1e-9)}
        if not short:
            return ""
        order = sorted(short, key=lambda j: j != joint)  # the joint that diverged first
        shown = ", ".join(f"{j} ≥ {short[j]:g}" for j in order[:4])
        return (
            f" — the damping is unstable at {self.dt * 1e3:g} ms with this armature: raise it in "
            f"{self.robot.config.source.name} [robot.armature] ({shown}; srwbc-viz check says more)"
        )

    # ------------------------------------------------------------------------------- publishing
    def snapshot(self) -> Snapshot:
        """The state to publish now (see :class:`Snapshot`)."""
        ctrl = self.controller
        q, dq = self.world.state()
        dyn = self._pose_dyn
        dyn.update_placements(q)
        A = len(self.anchors)
        pos, rot = np.zeros((A, 3)), np.tile(np.eye(3), (A, 1, 1))
        target_pos, target_rot = pos.copy(), rot.copy()
        slot = {name: k for k, name in enumerate(self.anchors)}
        posed: set[int] = set()
        for i, task in enumerate(ctrl.tasks):
            if task.anchor is None:
                continue
            k = slot[task.anchor]
            if k not in posed:  # the first task on an anchor gives its pose; the others' references refine the target
                posed.add(k)
                pos[k], rot[k] = task.anchor_pose(dyn)
                target_pos[k], target_rot[k] = pos[k], rot[k]
            ref = ctrl.reference(i)
            if ref is not None:
                target_pos[k], target_rot[k] = task.target_pose(ref.position, target_pos[k], target_rot[k])
        sched = ctrl.schedule
        directions = np.zeros((len(ctrl.tasks), 3, 3))
        for i, task in enumerate(ctrl.tasks):
            if task.dim == 3:
                directions[i] = ctrl.singular_directions(i)
        return Snapshot(
            t=self.t,
            q=q,
            dq=dq,
            tau_rate=self.tau_rate,
            step=self.last,
            enabled=sched.enabled.copy(),
            max_reflected_inertia=sched.max_reflected_inertia.copy(),
            activation_width_ratio=sched.activation_width_ratio.copy(),
            target_override=np.array([name in self.targets for name in ctrl.task_names]),
            anchors=self.anchors,
            anchor_pos=pos,
            anchor_rot=rot,
            target_pos=target_pos,
            target_rot=target_rot,
            transition=ctrl.params.transition,
            null_space_compliance=ctrl.params.null_space_compliance,
            directions=directions,
        )

    def follow(self, other: Engine) -> None:
        """Take the state of another engine of the same scenario (the ghost joining the main robot): time,
        joint state and every state the ghost carries (``GHOST in carried_by``: task settings and targets,
        null-space compliance, wrenches and springs), its own of what it does not (the transition mode);
        then what is no command's: pending events, the admittance state, the controller's step-to-step
        state. CommandError if ``other`` diverged or runs another hierarchy."""
        if other.diverged:
            raise C.CommandError(f"the main robot diverged ({other.diverged})")
        if other.controller.task_names != self.controller.task_names or other.n != self.n:
            raise C.CommandError("the ghost runs another scenario than the main robot")
        q, dq = other.world.state()
        commands = other.capture(C.GHOST) + self.capture(C.RESTART, without=C.GHOST)
        self.restore(C.RestoreState.of(other.t, q, dq, commands))
        self._events = list(other._events)
        self.q_adm, self.v_adm = other.q_adm.copy(), other.v_adm.copy()
        self.controller.adopt_state(other.controller)
        self.tau_prev = None if other.tau_prev is None else other.tau_prev.copy()
        self.tau_rate = other.tau_rate
        self._tau_applied = other._tau_applied.copy()
        self.contacts = other.contacts
        self.contact_sensor.copy_from(other.contact_sensor)
        self._had_wrenches = True
