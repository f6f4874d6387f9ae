"""Clocks: every component reads time from one of these, never from `time` directly.

Against hardware the wall clock runs and driver loops own their threads; against the simulator
a `SimClock` is advanced in lock-step by whoever steps the world, so runs are deterministic.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """Monotonic time source in seconds."""

    def now(self) -> float:
        """Current time, s (monotonic; the epoch is arbitrary)."""
        ...

    def sleep(self, seconds: float) -> None:
        """Block (wall) or advance nothing (sim) for `seconds`."""
        ...


class WallClock:
    """The host's monotonic clock."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class SimClock:
    """Simulated time, advanced explicitly by the lock-step stepper.

    `sleep` does not block: in lock-step nobody waits, the stepper advances time.
    """

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._t

    def advance(self, dt: float) -> float:
        """Move time forward by `dt` s (must be >= 0); returns the new time."""
        if dt < 0:
            raise ValueError(f"SimClock.advance: dt must be >= 0, got {dt}")
        with self._lock:
            self._t += dt
            return self._t

    def sleep(self, seconds: float) -> None:
        return None
