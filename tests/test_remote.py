"""The server's command endpoint (``srwbc-viz serve --api-port``, :mod:`srwbc_viz.viz.remote`) on a stand-in
app: a command reaches the supervisor's ``send`` for the page's session and its ack comes back to the client;
a refusal carries its reason; commands the loop answers without an ack, unreadable bodies and unknown fields
are refused. (tests/test_examples.py drives a real server through it.)"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from srwbc_viz.sim import commands as C
from srwbc_viz.viz.remote import Client, CommandEndpoint


class _Sim:
    def __init__(self):
        self.sent: list[tuple[C.Command, str | None]] = []
        self.endpoint: CommandEndpoint | None = None
        self.info = None
        self.telemetry = None

    def send(self, cmd, session=None):
        cmd.validate()
        self.sent.append((cmd, session))
        request_id = len(self.sent)
        ok = not (isinstance(cmd, C.SetThreshold) and cmd.task == "nope")
        # the loop's ack, read later by the app's update on its own thread
        ack = C.Ack(request_id, ok, "" if ok else "unknown task 'nope'")
        threading.Timer(0.05, lambda: self.endpoint.answered([ack])).start()
        return request_id


class _App:
    session = "session-1"

    def __init__(self):
        self.sim = _Sim()
        self.rejected: list[str] = []
        self._lock = threading.Lock()

    def call(self, fn, *args):
        with self._lock:  # (the real app runs it on viser's loop)
            return fn(*args)

    def reject(self, reason, client=None):
        self.rejected.append(reason)


@pytest.fixture
def served():
    app = _App()
    endpoint = CommandEndpoint(app, 0)
    app.sim.endpoint = endpoint
    yield app, Client(endpoint.url, timeout=5.0)
    endpoint.close()


def test_a_command_goes_to_the_pages_session_and_its_ack_comes_back(served):
    app, client = served
    ack = client.request(C.SetTarget("right_tcp_position", (0.5, -0.3, 1.1)))
    assert ack.ok and ack.reason == ""
    assert app.sim.sent == [(C.SetTarget("right_tcp_position", (0.5, -0.3, 1.1)), "session-1")]
    refused = client.request(C.SetThreshold("nope", 10.0))
    assert not refused.ok and refused.reason == "unknown task 'nope'"
    assert client.request(C.Pause()).ok  # the loop's commands too


def test_what_is_refused_before_the_loop(served):
    app, client = served
    bad = client.request(C.SetThreshold("right_tcp_position", -1.0))  # fails validate(): never sent
    assert not bad.ok and bad.reason and app.rejected == [bad.reason]
    stats = client.request(C.GetStats())
    assert not stats.ok and "answered by the loop itself" in stats.reason
    assert [type(c) for c, _ in app.sim.sent] == []
    import urllib.request

    req = urllib.request.Request(f"{client.url}/command", data=b'{"command": ["NoSuchCommand", {}]}', method="POST")
    reply = client._open(req)
    assert reply["ok"] is False and "NoSuchCommand" in reply["reason"]


def test_state_gives_the_newest_frames_fields(served):
    app, client = served
    frame = np.zeros((), dtype=[("t", "f8"), ("q", "f8", (3,))])
    frame["t"], frame["q"] = 1.25, [0.1, 0.2, 0.3]

    class Telemetry:
        def latest(self):
            return frame

    app.sim.telemetry = Telemetry()
    state = client.state("t", "q")
    assert state["fields"] == {"t": 1.25, "q": [0.1, 0.2, 0.3]}
    assert "no field zz" in client.state("t", "zz")["error"]
