"""Real-time scheduling of a driver's control thread: raised where permitted, else said why."""

from __future__ import annotations

import os
import threading
import time

import pytest

from drivers.clock import WallClock
from drivers.control_loop import ControlLoop
from drivers.realtime import request_realtime


def _run_briefly(loop: ControlLoop, cycles: int = 20) -> None:
    loop.start()
    deadline = time.monotonic() + 5.0
    while loop.cycles < cycles and time.monotonic() < deadline:
        time.sleep(0.01)
    loop.stop()


def test_a_priority_outside_linux_range_is_refused_before_any_thread_starts() -> None:
    for bad in (0, 100, -5):
        with pytest.raises(ValueError, match=r"realtime_priority must be in \[1, 99\]"):
            ControlLoop(lambda: None, 0.002, WallClock(), realtime_priority=bad)
    with pytest.raises(ValueError, match="must be in"):
        request_realtime(0)


def test_without_permission_the_loop_keeps_running_and_says_why(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    loop = ControlLoop(lambda: None, 0.002, WallClock(), realtime_priority=50)
    _run_briefly(loop)
    assert loop.cycles >= 20
    assert loop.realtime is False and "not permitted" in (loop.realtime_refused or "")


def test_where_permitted_only_the_loop_thread_runs_under_sched_fifo() -> None:
    policies: list[int] = []
    loop = ControlLoop(lambda: policies.append(os.sched_getscheduler(0)), 0.002, WallClock(), realtime_priority=10)
    _run_briefly(loop)
    if not loop.realtime:
        pytest.skip(f"this machine does not permit SCHED_FIFO: {loop.realtime_refused}")
    assert policies and set(policies) == {os.SCHED_FIFO}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the caller's thread is left alone
    assert threading.current_thread() is threading.main_thread()


def test_without_a_priority_the_loop_is_ordinary() -> None:
    policies: list[int] = []
    loop = ControlLoop(lambda: policies.append(os.sched_getscheduler(0)), 0.002, WallClock())
    _run_briefly(loop)
    assert loop.realtime is False and loop.realtime_refused is None
    assert set(policies) == {os.SCHED_OTHER}
