"""The GUI process without a browser: which thread talks to viser, and what a failing part of an update does."""

from __future__ import annotations

import logging
import socket
import sys
import threading
import time

import pytest
import viser
from viser.infra import _async_message_buffer

from srwbc_viz.viz.app import App


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(condition, what: str, timeout: float = 30.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"never happened: {what} (waited {timeout:.0f} s)")


@pytest.fixture(scope="module")
def pushes():
    """The thread of every message queued with viser (AsyncMessageBuffer.push is where viser 1.1.1 sets an
    asyncio.Event from the calling thread), except those of viser's own constructor (its default scene,
    queued before the server accepts a client)."""
    calls: list[int] = []
    original = _async_message_buffer.AsyncMessageBuffer.push

    def in_viser_constructor() -> bool:
        frame = sys._getframe(2)
        while frame is not None:
            if frame.f_code.co_name == "__init__" and isinstance(frame.f_locals.get("self"), viser.ViserServer):
                return True
            frame = frame.f_back
        return False

    def recording(self, message):
        if not in_viser_constructor():
            calls.append(threading.get_ident())
        return original(self, message)

    _async_message_buffer.AsyncMessageBuffer.push = recording
    try:
        yield calls
    finally:
        _async_message_buffer.AsyncMessageBuffer.push = original


@pytest.fixture(scope="module")
def app(pushes):
    instance = App(host="127.0.0.1", port=_free_port()).start()
    try:
        wait_until(lambda: instance.scene_updates > 10, "the GUI updating", 60)
        yield instance
    finally:
        instance.stop()


def test_only_the_event_loop_thread_queues_viser_messages(app, pushes):
    """Building the page, updating it and the callbacks all queue their messages on viser's event loop
    thread: no other thread sets viser's asyncio events (the cause of the crash of issue 12)."""
    loop_thread = app.call(threading.get_ident)
    assert loop_thread != threading.get_ident()
    start = len(pushes)
    wait_until(lambda: len(pushes) > start + 50, "the update queueing messages")
    threads = set(pushes)  # from App.__init__ on
    assert threads == {loop_thread}, f"viser messages queued from {len(threads - {loop_thread})} other thread(s)"


def test_a_failing_part_is_logged_once_counted_shown_and_the_rest_keeps_running(app, caplog, monkeypatch):
    """A panel update that raises on every call: the first failure is logged with its traceback, the next
    ones only counted; the status line shows the count, and the scene keeps updating."""
    calls = []

    def broken(frame, *args):
        calls.append(1)
        raise ValueError("a broken panel")

    caplog.set_level(logging.ERROR, logger="srwbc_viz.gui")
    count0 = app.faults.count
    monkeypatch.setattr(app.tasks, "show", broken)
    wait_until(lambda: len(calls) >= 5, "the broken panel called five times")
    monkeypatch.undo()
    assert app.faults.count - count0 >= 5
    records = [r for r in caplog.records if r.name == "srwbc_viz.gui"]
    assert len(records) == 1 and records[0].exc_info and "a broken panel" in str(records[0].exc_info[1])
    assert "tasks: ValueError: a broken panel" in app.faults.last
    wait_until(lambda: f"GUI errors {app.faults.count}" in app.controls.status.content, "the count in the status")
    updates = app.scene_updates
    wait_until(lambda: app.scene_updates > updates + 10, "the scene still updating")


def test_a_value_outside_a_widgets_range_is_named_and_refused(app):
    """What a person can type into a slider's number field but the widget cannot hold: NaN, infinities,
    values beyond its range; in range is fine."""
    from srwbc_viz.viz.panels import out_of_range

    fx = app.push.sliders[0]
    threshold = app.tasks.levels[3].threshold
    assert out_of_range(fx, 150.0) is None and out_of_range(threshold, 30.0) is None
    assert "not a finite number" in out_of_range(fx, float("nan"))
    assert "not a finite number" in out_of_range(fx, float("-inf"))
    assert "outside the field's range [-200, 200]" in out_of_range(fx, 1e300)
    assert "max reflected [kg]: 1e+300 is outside the field's range [1, 100]" in out_of_range(threshold, 1e300)
