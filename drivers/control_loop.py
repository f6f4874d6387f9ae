"""The fixed-rate loop that runs a driver's `step()` on its own thread (hardware only), and the
lifecycle/fault plumbing every device driver shares.

In simulation nobody starts the thread: the lock-step stepper calls `step()` after advancing a
`SimClock`, so a driver behaves identically in both worlds, cycle for cycle.
"""

from __future__ import annotations

import abc
import logging
import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from drivers.clock import Clock, SimClock
from drivers.messages import DriverError, DriverFault, DriverFaultError, FaultKind
from drivers.realtime import PRIORITY_RANGE, request_realtime
from drivers.transport import Transport

log = logging.getLogger(__name__)


class ControlLoop:
    """Calls `step` every `period_s` on a daemon thread, on absolute deadlines (no drift).

    A late cycle is not made up for: if a cycle overruns by more than one period, the schedule
    restarts from now (counted in `overruns`). `on_error` receives an exception raised by `step`;
    the loop keeps running so that the driver can keep sending its stop frame.
    The last `record` cycle start times are kept for `periods()` (the benchmark reads them).
    `realtime_priority` (1-99) runs the loop's thread under SCHED_FIFO where permitted
    (drivers/realtime.py); `realtime` then says whether it does, `realtime_refused` why not.
    """

    def __init__(
        self,
        step: Callable[[], None],
        period_s: float,
        clock: Clock,
        *,
        name: str = "control-loop",
        on_error: Callable[[BaseException], None] | None = None,
        record: int = 0,
        realtime_priority: int | None = None,
    ) -> None:
        if period_s <= 0:
            raise ValueError(f"ControlLoop: period_s must be > 0, got {period_s}")
        lo, hi = PRIORITY_RANGE
        if realtime_priority is not None and not lo <= realtime_priority <= hi:
            raise ValueError(f"ControlLoop: realtime_priority must be in [{lo}, {hi}], got {realtime_priority}")
        if isinstance(clock, SimClock):
            raise DriverError("ControlLoop needs a clock that really sleeps; under a SimClock call step() in lock-step")
        self._step = step
        self.period_s = period_s
        self._clock = clock
        self._name = name
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._starts = np.zeros(max(record, 0), dtype=np.float64)
        self._count = 0
        self.overruns = 0
        self.realtime_priority = realtime_priority
        self.realtime = False
        self.realtime_refused: str | None = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def cycles(self) -> int:
        return self._count

    def start(self) -> None:
        if self.running:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        self._thread = None

    def periods(self) -> NDArray[np.float64]:
        """Intervals between recorded cycle starts, s (oldest first)."""
        n = min(self._count, len(self._starts))
        if n < 2:
            return np.zeros(0)
        if self._count <= len(self._starts):
            starts = self._starts[:n]
        else:
            i = self._count % len(self._starts)
            starts = np.concatenate([self._starts[i:], self._starts[:i]])
        return np.diff(starts)

    def _run(self) -> None:
        if self.realtime_priority is not None:
            self.realtime_refused = request_realtime(self.realtime_priority)
            self.realtime = self.realtime_refused is None
            if self.realtime_refused:
                log.warning("%s: runs without real-time scheduling: %s", self._name, self.realtime_refused)
        clock, period = self._clock, self.period_s
        deadline = clock.now()
        while not self._stop.is_set():
            now = clock.now()
            if len(self._starts):
                self._starts[self._count % len(self._starts)] = now
            self._count += 1
            try:
                self._step()
            except BaseException as exc:  # keep the loop alive: it must keep sending stops
                if self._on_error is not None:
                    self._on_error(exc)
                else:
                    log.exception("%s: step raised", self._name)
            deadline += period
            now = clock.now()
            if now - deadline > period:
                self.overruns += 1
                deadline = now
            clock.sleep(deadline - now)


@dataclass
class DriverStats:
    """Counters a driver keeps (cycles and frames, not bytes)."""

    cycles: int = 0
    frames_sent: int = 0
    states_received: int = 0
    frames_rejected: int = 0
    command_timeouts: int = 0
    state_timeouts: int = 0
    clamped: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class DriverCore(abc.ABC):
    """Shared lifecycle of device drivers: lock, latched fault, stats, thread, context manager.

    Subclasses implement `_cycle()` (one control cycle, called with the lock held) and
    `_send_stop()` (one stop/hold frame, lock held).
    """

    def __init__(self, transport: Transport, clock: Clock, rate_hz: float, name: str) -> None:
        if rate_hz <= 0:
            raise ValueError(f"{name}: rate_hz must be > 0, got {rate_hz}")
        self.transport = transport
        self.clock = clock
        self.name = name
        self.period_s = 1.0 / rate_hz
        self.stats = DriverStats()
        self._lock = threading.RLock()
        self._fault: DriverFault | None = None
        self._loop: ControlLoop | None = None
        self._closed = False

    # ------------------------------------------------------------------ faults
    @property
    def fault(self) -> DriverFault | None:
        """The latched fault, or None when the driver accepts commands."""
        return self._fault

    def _raise_fault(self, kind: FaultKind, detail: str) -> None:
        if self._fault is None:
            self._fault = DriverFault(kind, detail, self.clock.now(), self.name)
            log.warning("%s", self._fault)

    def _check_fault(self) -> None:
        if self._closed:
            raise DriverError(f"{self.name}: driver is closed")
        if self._fault is not None:
            raise DriverFaultError(self._fault)

    def clear_fault(self) -> None:
        """Forget the latched fault; the watchdogs set it again next cycle if the cause persists."""
        with self._lock:
            self._fault = None
            self._on_fault_cleared()

    def _on_fault_cleared(self) -> None:
        pass

    def safe_stop(self, reason: str = "") -> None:
        """Latch a SAFE_STOP fault and send one stop frame now (the loop keeps sending them)."""
        with self._lock:
            self._raise_fault(FaultKind.SAFE_STOP, reason or "safe stop requested")
            if not self._closed:
                try:
                    self._send_stop()
                except OSError as exc:
                    log.warning("%s: stop frame not sent: %s", self.name, exc)

    # ------------------------------------------------------------------ cycle
    def step(self) -> None:
        """Exactly one control cycle: read state, run watchdogs, send one command frame."""
        with self._lock:
            if self._closed:
                raise DriverError(f"{self.name}: step() after close()")
            self.stats.cycles += 1
            self._cycle()

    @abc.abstractmethod
    def _cycle(self) -> None:
        """The device-specific cycle: decode state, run watchdogs, encode and send."""

    @abc.abstractmethod
    def _send_stop(self) -> None:
        """Send the device's safe-stop frame."""

    def _on_loop_error(self, exc: BaseException) -> None:
        with self._lock:
            self._raise_fault(FaultKind.EXCEPTION, f"{type(exc).__name__}: {exc}")
            try:
                self._send_stop()
            except Exception:  # the carrier itself may be what failed
                pass

    # ------------------------------------------------------------------ lifecycle
    def start(self, record_periods: int = 0, realtime_priority: int | None = None):  # type: ignore[no-untyped-def]
        """Run `step()` at the configured rate on a thread (hardware), under SCHED_FIFO at
        `realtime_priority` where permitted (see `ControlLoop`). Returns self."""
        if self._closed:
            raise DriverError(f"{self.name}: start() after close()")
        if self._loop is None:
            self._loop = ControlLoop(self.step, self.period_s, self.clock, name=f"{self.name}-loop",
                                     on_error=self._on_loop_error, record=record_periods,
                                     realtime_priority=realtime_priority)  # fmt: skip
        self._loop.start()
        return self

    @property
    def loop(self) -> ControlLoop | None:
        return self._loop

    def close(self, stop_frames: int = 3) -> None:
        """Stop the thread, send `stop_frames` stop frames, close the transport. Idempotent."""
        if self._closed:
            return
        if self._loop is not None:
            self._loop.stop()
        with self._lock:
            for _ in range(stop_frames):
                try:
                    self._send_stop()
                except Exception as exc:
                    log.warning("%s: stop frame on close not sent: %s", self.name, exc)
                    break
            self._closed = True
            self.transport.close()

    def __enter__(self):  # type: ignore[no-untyped-def]
        return self

    def __exit__(self, exc_type, exc, tb) -> None:  # type: ignore[no-untyped-def]
        if exc is not None:
            self.safe_stop(f"exception in caller: {type(exc).__name__}: {exc}")
        self.close()
