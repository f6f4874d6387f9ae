"""Lock-step wiring shared by the driver tests: a driver, a controller stand-in and a plant
stepped together on a SimClock, with every frame the driver sends recorded.

A plain module with a unique name (not conftest.py): test modules import it directly."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from drivers.clock import SimClock
from drivers.transport import Transport

DT = 0.002


class RecordingTransport:
    """Wraps a transport and keeps (time, frame) for every frame sent through it."""

    def __init__(self, inner: Transport, clock: SimClock) -> None:
        self.inner = inner
        self.clock = clock
        self.sent: list[tuple[float, bytes]] = []

    @property
    def counters(self):  # type: ignore[no-untyped-def]
        return self.inner.counters

    def send(self, frame: bytes) -> None:
        self.sent.append((self.clock.now(), frame))
        self.inner.send(frame)

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        return self.inner.receive(timeout_s)

    def close(self) -> None:
        self.inner.close()


@dataclass
class LockStep:
    clock: SimClock
    driver: Any
    controller: Any
    plant: Any
    wire: RecordingTransport
    ticks: int = field(default=0)

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            self.clock.advance(DT)
            self.driver.step()
            self.controller.step()
            self.plant.advance(DT)
            self.ticks += 1

    def run_for(self, seconds: float) -> None:
        self.tick(int(round(seconds / DT)))
