r"""The running server driven from another Python process: the typed commands the GUI sends, over HTTP.

``srwbc-viz serve --api-port PORT`` opens :class:`CommandEndpoint` beside the page, on 127.0.0.1 only (whatever
``--host`` is: anyone who can reach it can drive the robot, as anyone who can open the page can). A
:class:`Client` in your own script sends a command (:mod:`srwbc_viz.sim.commands`: ``SetTarget``,
``ApplyWrench``, ``SetThreshold``, ``Pause``, ``LoadScenario``, ...) and gets the loop's :class:`~srwbc_viz.sim
.commands.Ack`; the command takes the page's own path (the session the page shows, the supervisor's checks, a
refusal shown on the page too), so the page and the script see the same simulation.

The wire (JSON, one request per HTTP call):

- ``POST /command`` with ``{"command": [type, fields]}`` (:func:`~srwbc_viz.sim.commands.command_to_json`) →
  ``{"ok": bool, "reason": str}``. A command the loop answers with something other than an ack
  (``GetStats``, ``GetSessionLog``, ``ResetStats``) is refused.
- ``GET /state?fields=t,q,anchor_pos`` → ``{"session", "scenario", "tasks", "joints", "anchors", "fields":
  {name: value}}``: the newest telemetry frame's fields (every declared quantity,
  :mod:`srwbc_viz.sim.quantities`) as JSON numbers.
"""

from __future__ import annotations

import concurrent.futures
import json
import threading
import urllib.error
import urllib.parse
import urllib.request
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from srwbc_viz.errors import SrwbcError
from srwbc_viz.sim import commands as C

__all__ = ["Client", "CommandEndpoint"]

ACK_TIMEOUT = 10.0  # [s] the longest a request waits for the loop's ack


class CommandEndpoint:
    """The HTTP endpoint of a running :class:`~srwbc_viz.viz.app.App` (module docstring). ``port`` 0: any
    free port (``self.port`` says which)."""

    def __init__(self, app, port: int):
        self.app = app
        self._waiting: dict[int, concurrent.futures.Future] = {}
        endpoint = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # (the http.server API names)
                if self.path != "/command":
                    return self._reply(404, {"error": f"no {self.path}; POST /command"})
                try:
                    body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))) or b"{}")
                    cmd = C.command_from_json(body["command"], loop=True)
                except (KeyError, TypeError, ValueError, SrwbcError) as exc:
                    return self._reply(400, {"ok": False, "reason": f"not a command: {exc}"})
                self._reply(200, endpoint.request(cmd))

            def do_GET(self):
                url = urllib.parse.urlparse(self.path)
                if url.path != "/state":
                    return self._reply(404, {"error": f"no {url.path}; GET /state?fields=t,q"})
                fields = [f for f in urllib.parse.parse_qs(url.query).get("fields", ["t"])[0].split(",") if f]
                self._reply(200, endpoint.state(fields))

            def _reply(self, code: int, payload: dict) -> None:
                data = json.dumps(payload).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):  # quiet: the server's console is the page's
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self._thread = threading.Thread(target=self.server.serve_forever, name="srwbc-api", daemon=True)
        self._thread.start()

    def request(self, cmd: C.Command) -> dict:
        """Send ``cmd`` as the page does and wait for the loop's ack: {"ok", "reason"}."""
        if type(cmd).answer is not C.Command.answer:
            return {"ok": False, "reason": f"{type(cmd).__name__} is answered by the loop itself, not acknowledged"}
        future: concurrent.futures.Future = concurrent.futures.Future()
        try:
            self.app.call(self._send, cmd, future)
            ack = future.result(timeout=ACK_TIMEOUT)
        except concurrent.futures.TimeoutError:
            return {"ok": False, "reason": f"no answer from the simulation in {ACK_TIMEOUT:g} s"}
        return {"ok": bool(ack.ok), "reason": ack.reason}

    def _send(self, cmd: C.Command, future: concurrent.futures.Future) -> None:
        """(On viser's loop, where the acks are read: the future is registered before its ack can come.)"""
        try:
            request_id = self.app.sim.send(cmd, session=self.app.session)
        except C.CommandError as exc:
            self.app.reject(str(exc))
            future.set_result(C.Ack(-1, False, str(exc)))
            return
        self._waiting[request_id] = future

    def answered(self, acks) -> None:
        """The loop's acks read by the app's update (on viser's loop): resolve the requests waiting for them."""
        for ack in acks:
            future = self._waiting.pop(ack.request_id, None)
            if future is not None:
                future.set_result(ack)

    def state(self, fields: list[str]) -> dict:
        return self.app.call(self._state, fields)

    def _state(self, fields: list[str]) -> dict:
        info, telemetry = self.app.sim.info, self.app.sim.telemetry
        frame = telemetry.latest() if telemetry is not None else None
        out = {"session": None, "scenario": None, "tasks": [], "joints": [], "anchors": [], "fields": {}}
        if info is not None:
            out.update(
                session=info.session,
                scenario=info.scenario,
                tasks=list(info.task_names),
                joints=list(info.joints),
                anchors=list(info.anchors),
            )
        if frame is not None:
            names = frame.dtype.names
            unknown = [f for f in fields if f not in names]
            if unknown:
                out["error"] = f"no field {', '.join(unknown)}; fields: {', '.join(names)}"
            out["fields"] = {f: _plain(frame[f]) for f in fields if f in names}
        return out

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def _plain(value):
    arr = np.asarray(value)
    if arr.dtype.kind == "S":
        return arr.astype(str).tolist()
    return arr.tolist()


class Client:
    """Drive a running server (``srwbc-viz serve --api-port PORT``) from Python.

    Example::

        from srwbc_viz.sim import commands as C
        from srwbc_viz.viz.remote import Client

        sim = Client("http://127.0.0.1:8081")
        ack = sim.request(C.SetTarget("right_tcp_position", (0.5, -0.3, 1.1)))
        ack.ok, ack.reason
        sim.state("t", "anchor_pos")["fields"]["anchor_pos"]
    """

    def __init__(self, url: str = "http://127.0.0.1:8081", timeout: float = ACK_TIMEOUT + 5.0):
        self.url = url.rstrip("/")
        self.timeout = timeout

    def request(self, cmd: C.Command) -> C.Ack:
        """Send a command; the loop's Ack (``ok``, ``reason``). SrwbcError if the server cannot be reached."""
        body = json.dumps({"command": C.command_to_json(cmd)}).encode()
        req = urllib.request.Request(
            f"{self.url}/command", data=body, headers={"Content-Type": "application/json"}, method="POST"
        )
        reply = self._open(req)
        return C.Ack(-1, bool(reply.get("ok")), str(reply.get("reason", "")))

    def state(self, *fields: str) -> dict:
        """The newest frame's ``fields`` and the session (module docstring), as JSON values."""
        return self._open(f"{self.url}/state?fields={','.join(fields)}")

    def _open(self, req) -> dict:
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as response:
                return json.loads(response.read())
        except urllib.error.HTTPError as exc:
            return json.loads(exc.read() or b"{}")
        except (urllib.error.URLError, OSError) as exc:
            raise SrwbcError(f"cannot reach the srwbc-viz server at {self.url}: {exc}") from None
