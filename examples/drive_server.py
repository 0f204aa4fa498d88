"""Drive the running server from Python: the typed commands the GUI sends, from a script of your own.

``srwbc-viz serve --api-port 8081`` serves the page as usual and also takes commands from scripts on
http://127.0.0.1:8081 (loopback only). ``srwbc_viz.viz.remote.Client`` sends the same command objects the page's
widgets send (``srwbc_viz.sim.commands``: ``SetTarget``, ``ApplyWrench``, ``ClearWrench``, ``SetThreshold``,
``Pause``, ...), each answered by the loop's ``Ack`` (``ok``, or the reason it was refused), and reads the newest
telemetry frame (``client.state("t", "anchor_pos")``). A person watching the page sees what the script does.

What it does: it starts the server itself (or uses yours: ``--url``), then moves the right hand's target 5 cm
up and waits 1.5 s of simulated time, pushes the left hand down with 20 N for 1 s and lets go, sends a command
for a task that does not exist (refused, with the reason), and pauses the simulation. It prints how far each
hand moved and the refusal.

Run it::

    python examples/drive_server.py                           # starts srwbc-viz serve on ports 8090/8091
    python examples/drive_server.py --url http://127.0.0.1:8081   # a server you started with --api-port 8081
    python examples/drive_server.py --quick                   # shorter waits (CI)
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time

import numpy as np

from srwbc_viz.errors import SrwbcError
from srwbc_viz.sim import commands as C
from srwbc_viz.viz.remote import Client


def start_server(port: int, api_port: int) -> subprocess.Popen:
    """``srwbc-viz serve`` with the command endpoint, in its own process group (stopped by SIGTERM)."""
    cmd = [sys.executable, "-m", "srwbc_viz.cli", "serve", "--port", str(port), "--api-port", str(api_port)]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def wait_ready(client: Client, timeout: float = 180.0) -> dict:
    """The server's first state with a session (it compiles and warms up the loop first)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            state = client.state("t")
            if state.get("session") and state["fields"]:
                return state
        except SrwbcError:
            pass
        time.sleep(0.5)
    raise SystemExit(f"no server at {client.url} after {timeout:.0f} s")


def wait_sim(client: Client, seconds: float) -> None:
    """Wait until the simulation has advanced ``seconds`` (it runs at real time unless slowed down)."""
    t_end = client.state("t")["fields"]["t"] + seconds
    while client.state("t")["fields"]["t"] < t_end:
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default=None, help="a running server's command endpoint (default: start one)")
    parser.add_argument("--port", type=int, default=8090, help="the page's port of the server started here")
    parser.add_argument("--quick", action="store_true", help="shorter waits (for CI)")
    args = parser.parse_args(argv)
    hold = 1.0 if args.quick else 1.5

    server = None if args.url else start_server(args.port, args.port + 1)
    client = Client(args.url or f"http://127.0.0.1:{args.port + 1}")
    try:
        state = wait_ready(client)
        right, left = state["anchors"].index("right_tcp"), state["anchors"].index("left_tcp")
        start = np.array(client.state("anchor_pos")["fields"]["anchor_pos"])

        target = tuple(start[right] + [0.0, 0.0, 0.05])
        target_ack = client.request(C.SetTarget("right_tcp_position", target))
        wait_sim(client, hold)
        moved = np.array(client.state("anchor_pos")["fields"]["anchor_pos"])

        push_ack = client.request(C.ApplyWrench("push", "left_tcp", (0.0, 0.0, -20.0)))
        wait_sim(client, 1.0)
        pushed = np.array(client.state("anchor_pos")["fields"]["anchor_pos"])
        client.request(C.ClearWrench("push"))

        refused = client.request(C.SetThreshold("no_such_task", 10.0))
        pause_ack = client.request(C.Pause())
        t_paused = client.state("t")["fields"]["t"]
        time.sleep(0.3)
        still = client.state("t")["fields"]["t"]
    finally:
        if server is not None:
            server.send_signal(signal.SIGTERM)
            server.wait(30)

    return {
        "set_target": target_ack.ok,
        "right_hand_rise_mm": round(1000 * float(moved[right][2] - start[right][2]), 2),
        "right_hand_error_mm": round(1000 * float(np.linalg.norm(moved[right] - target)), 2),
        "push": push_ack.ok,
        "left_hand_drop_mm": round(1000 * float(moved[left][2] - pushed[left][2]), 2),
        "refused": refused.ok is False,
        "refusal": refused.reason,
        "paused": pause_ack.ok and still == t_paused,
    }


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
