"""Serving the page: whether an address is this machine only, the warning when it is not, the port check,
and closing the connections of clients that stopped taking data."""

from __future__ import annotations

import ipaddress
import socket
import time

from srwbc_viz.errors import SrwbcError

__all__ = ["STALL_AFTER", "check_port_free", "drop_stalled", "exposure_warning", "is_loopback"]

STALL_AFTER = 10.0  # [s] a client whose connection has taken none of the data waiting for it this long is gone


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or a name) is this machine only (127.0.0.0/8, ::1, localhost)."""
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        pass
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, None)}
    except OSError:
        return False
    return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)


def exposure_warning(host: str, port: int) -> str:
    """What to say when serving beyond this machine ("" on loopback)."""
    if is_loopback(host):
        return ""
    return (
        f"served on {host}:{port}: anyone who can reach this port can watch and drive the simulation "
        "(viser has no access control; see docs/sharing.md)"
    )


def check_port_free(host: str, port: int) -> None:
    """Raise SrwbcError if ``host:port`` cannot be bound (viser would silently take port + 1)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise SrwbcError(
                f"cannot serve on http://{host}:{port}: {exc.strerror or exc} "
                f"(is another app running? choose another --port)"
            ) from None


def drop_stalled(server, stalls: dict, gizmos=None) -> dict:
    """Close the connections that stopped taking data (their drags end with them).

    A network that vanishes sends no close and no reset. The websocket keepalive (a ping every 20 s)
    would notice, but its ping waits behind the data already queued for that client, and with the
    GUI streaming to it the queue is full within seconds: the ping never leaves, and the connection
    (with a held drag's spring) would stay until TCP gives up, ~15 min. So: a connection whose unsent
    data has not shrunk for STALL_AFTER seconds is aborted; viser then ends the client's drags and
    forgets it. viser 1.1.1 has no public handle on a client's connection, hence the defensive reach
    into its websocket server (if that changes, the keepalive and TCP remain).
    """
    connections = getattr(getattr(server, "_websock_server", None), "_live_connections", None)
    if not isinstance(connections, dict):
        return stalls
    now = time.monotonic()
    seen = {}
    for client_id, connection in list(connections.items()):
        transport = getattr(connection, "transport", None)
        if transport is None or transport.is_closing():
            continue
        queued = transport.get_write_buffer_size()
        last = stalls.get(client_id)
        if queued == 0 or last is None or queued < last[0]:
            seen[client_id] = (queued, now)
            continue
        seen[client_id] = last
        if now - last[1] >= STALL_AFTER:
            print(
                f"srwbc-viz: client {client_id} took no data for {now - last[1]:.0f} s; closing its connection",
                flush=True,
            )
            if gizmos is not None:
                gizmos.drop_client(client_id)
            transport.abort()
    return seen
