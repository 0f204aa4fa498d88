r"""The loop process and its parent-side handle (:class:`SimProcess`).

Why a process: the GUI (viser scene updates, ~7 ms of Python for a URDF robot) would otherwise share the
GIL with the 1 kHz loop and make it miss ticks. The loop never waits for the GUI: it writes telemetry
frames into a shared-memory ring (:mod:`srwbc_viz.sim.telemetry`) and reads commands from a queue
without blocking.

Messages, all typed: parent → loop :class:`~srwbc_viz.sim.commands.Request`; loop → parent
:class:`Started`, :class:`~srwbc_viz.sim.loop.TelemetryReady`, :class:`~srwbc_viz.sim.commands.Ack`,
:class:`~srwbc_viz.sim.loop.Stats`, :class:`Crashed`.
"""

from __future__ import annotations

import gc
import itertools
import multiprocessing as mp
import queue
import time
import traceback
from collections import deque
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from srwbc_viz.errors import SrwbcError
from srwbc_viz.sim import commands as C
from srwbc_viz.sim.loop import Loop, Stats, TelemetryReady, raise_priority
from srwbc_viz.sim.telemetry import SessionInfo, Telemetry

__all__ = ["Crashed", "SimProcess", "Started"]


class Started(NamedTuple):
    """Loop → parent: the process is up, with the scheduling priority it obtained."""

    priority: str


class Crashed(NamedTuple):
    """Loop → parent: the loop ended with an exception."""

    reason: str
    traceback: str


def _loop_main(scenario: str, sensing: str, speed: float, commands, replies) -> None:
    loop = None
    try:
        priority = raise_priority()
        replies.put(Started(priority))
        loop = Loop(scenario, sensing, speed, commands, replies)
        loop.priority = priority
        gc.collect()
        gc.freeze()  # long-lived objects leave the collector: young-generation passes stay short
        loop.run()
    except BaseException as exc:  # report to the parent, then exit non-zero
        replies.put(Crashed(f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        raise
    finally:
        if loop is not None and loop.telemetry is not None:
            loop.telemetry.close(unlink=True)


class SimProcess:
    """Parent-side handle of the realtime loop process.

    Commands go out as :class:`~srwbc_viz.sim.commands.Request` with an id (:meth:`send` returns it);
    the loop answers each with an :class:`~srwbc_viz.sim.commands.Ack` of the same id.

    Args:
        scenario: Scenario name or path.
        sensing: "ideal" or "observer".
        speed: Initial realtime factor target.
        start_timeout: Seconds to wait for the loop to come up.
    """

    def __init__(self, scenario: str = "free", sensing: str = "ideal", speed: float = 1.0,
                 start_timeout: float = 120.0):
        ctx = mp.get_context("spawn")
        self.commands = ctx.Queue()
        self.replies = ctx.Queue()
        self.process = ctx.Process(target=_loop_main, args=(scenario, sensing, speed, self.commands, self.replies),
                                   name="srwbc-sim-loop", daemon=True)
        self.telemetry: Telemetry | None = None
        self.info: SessionInfo | None = None
        self.acks: deque[C.Ack] = deque(maxlen=100)
        self.crash: str | None = None
        self.priority = "unknown"
        self._ids = itertools.count(1)
        self._answers: dict[int, C.Ack | Stats] = {}
        self._generation = 0
        self.process.start()
        deadline = time.time() + start_timeout
        while self.telemetry is None:
            self.poll(timeout=0.2)
            if self.crash:
                raise SrwbcError(f"simulation process failed to start: {self.crash}")
            if not self.process.is_alive():
                raise SrwbcError(f"simulation process exited with code {self.process.exitcode} while starting")
            if time.time() > deadline:
                self.close()
                raise SrwbcError("simulation process did not start in time")

    def poll(self, timeout: float = 0.0) -> list[C.Ack]:
        """Read the loop's messages (acks, statistics, telemetry changes, crash reports); returns the acks."""
        acks = []
        while True:
            try:
                msg = self.replies.get(timeout=timeout) if timeout else self.replies.get_nowait()
            except queue.Empty:
                break
            timeout = 0.0
            if isinstance(msg, TelemetryReady):
                if self.telemetry is not None:
                    self.telemetry.close()
                self.telemetry = Telemetry(msg.layout, name=msg.name)
                self._generation += 1
                self.info = replace(msg.info, generation=self._generation)
            elif isinstance(msg, C.Ack):
                acks.append(msg)
                self.acks.append(msg)
                self._answers[msg.request_id] = msg
            elif isinstance(msg, Stats):
                self._answers[msg.request_id] = msg
            elif isinstance(msg, Crashed):
                self.crash = msg.reason
            elif isinstance(msg, Started):
                self.priority = msg.priority
        if len(self._answers) > 1000:  # answers nobody waited for
            for key in sorted(self._answers)[:-100]:
                del self._answers[key]
        return acks

    def send(self, cmd: C.Command) -> int:
        """Send a command; returns its request id (its Ack will carry it)."""
        request_id = next(self._ids)
        self.commands.put(C.Request(request_id, cmd))
        return request_id

    def _wait(self, request_id: int, timeout: float, what: str):
        deadline = time.time() + timeout
        while time.time() < deadline:
            self.poll(timeout=0.05)
            if request_id in self._answers:
                return self._answers.pop(request_id)
            if not self.alive:
                raise SrwbcError(self.death_message())
        raise SrwbcError(f"no answer to {what} within {timeout} s")

    def request(self, cmd: C.Command, timeout: float = 10.0) -> C.Ack:
        """Send a command and wait for its acknowledgement (``ack.ok``, ``ack.reason``)."""
        return self._wait(self.send(cmd), timeout, repr(cmd))

    def stats(self, timeout: float = 10.0) -> dict:
        """Whole-run loop statistics since the last ResetStats."""
        return self._wait(self.send(C.GetStats()), timeout, "GetStats").values

    @property
    def alive(self) -> bool:
        return self.process.is_alive()

    def death_message(self) -> str:
        self.poll()
        return (f"simulation process died (exit code {self.process.exitcode})"
                + (f": {self.crash}" if self.crash else ""))

    def latest(self) -> np.ndarray | None:
        self.poll()
        return self.telemetry.latest() if self.telemetry is not None else None

    def close(self) -> None:
        if self.process.is_alive():
            self.send(C.Quit())
            self.process.join(timeout=5)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=5)
        if self.telemetry is not None:  # the loop unlinks its block when it ends normally
            self.telemetry.close(unlink=self.process.exitcode not in (0, None))
            self.telemetry = None

    def __enter__(self) -> SimProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
