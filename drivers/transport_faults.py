"""Seeded fault injection around any transport: drops, delays, duplicates, corruption.

Faults apply to frames going out (`send`) and/or coming in (`receive`). Delays are measured
on the given clock, so with a `SimClock` a delayed frame reappears after exactly the simulated
delay: runs are deterministic for a given seed and step sequence.
"""

from __future__ import annotations

import heapq
import random
from dataclasses import dataclass

from drivers.clock import Clock
from drivers.transport import Transport, TransportCounters


@dataclass(frozen=True)
class FaultConfig:
    """Per-frame probabilities (0..1) and the delay range (s) of a delayed frame."""

    drop: float = 0.0
    delay: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0
    delay_s: tuple[float, float] = (0.002, 0.02)

    def __post_init__(self) -> None:
        for name in ("drop", "delay", "duplicate", "corrupt"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"FaultConfig.{name}: probability must be in [0, 1], got {p}")
        lo, hi = self.delay_s
        if not 0.0 <= lo <= hi:
            raise ValueError(f"FaultConfig.delay_s: need 0 <= low <= high, got {self.delay_s}")


class _Channel:
    """Faults for one direction; frames that survive come out of `release`."""

    def __init__(self, config: FaultConfig, rng: random.Random, clock: Clock, stats: TransportCounters) -> None:
        self.config = config
        self._rng = rng
        self._clock = clock
        self._stats = stats  # dropped = injected drops
        self._held: list[tuple[float, int, bytes]] = []
        self._seq = 0
        self.delayed = 0
        self.duplicated = 0
        self.corrupted = 0

    def _corrupt(self, frame: bytes) -> bytes:
        if not frame:
            return frame
        data = bytearray(frame)
        index = self._rng.randrange(len(data))
        data[index] ^= 1 << self._rng.randrange(8)
        self.corrupted += 1
        return bytes(data)

    def admit(self, frame: bytes) -> list[bytes]:
        """Frames to pass on now (0, 1 or 2); delayed ones are held for `release`."""
        c = self.config
        if self._rng.random() < c.drop:
            self._stats.dropped += 1
            return []
        copies = [frame]
        if self._rng.random() < c.duplicate:
            copies.append(frame)
            self.duplicated += 1
        out = []
        for copy in copies:
            if self._rng.random() < c.corrupt:
                copy = self._corrupt(copy)
            if self._rng.random() < c.delay:
                release_at = self._clock.now() + self._rng.uniform(*c.delay_s)
                heapq.heappush(self._held, (release_at, self._seq, copy))
                self._seq += 1
                self.delayed += 1
            else:
                out.append(copy)
        return out

    def release(self) -> list[bytes]:
        """Held frames whose delay has passed, oldest first."""
        now = self._clock.now()
        out = []
        while self._held and self._held[0][0] <= now:
            out.append(heapq.heappop(self._held)[2])
        return out


class FaultyTransport:
    """Wraps `inner`; injects `tx` faults on send and `rx` faults on receive.

    `counters` are the wrapper's own: `dropped` counts injected drops (plus the inner's drops),
    `sent`/`received` what passed through to/from the inner transport.
    """

    def __init__(
        self,
        inner: Transport,
        clock: Clock,
        *,
        tx: FaultConfig | None = None,
        rx: FaultConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.inner = inner
        self.counters = TransportCounters()
        rng = random.Random(seed)
        self._tx = _Channel(tx or FaultConfig(), random.Random(rng.random()), clock, self.counters)
        self._rx = _Channel(rx or FaultConfig(), random.Random(rng.random()), clock, self.counters)
        self._rx_ready: list[bytes] = []

    @property
    def injected(self) -> dict[str, int]:
        """How many faults were injected so far, by kind and direction."""
        return {
            "tx_delayed": self._tx.delayed,
            "tx_duplicated": self._tx.duplicated,
            "tx_corrupted": self._tx.corrupted,
            "rx_delayed": self._rx.delayed,
            "rx_duplicated": self._rx.duplicated,
            "rx_corrupted": self._rx.corrupted,
            "dropped": self.counters.dropped,
        }

    def _flush_tx(self) -> None:
        for frame in self._tx.release():
            self.inner.send(frame)
            self.counters.sent += 1

    def send(self, frame: bytes) -> None:
        self._flush_tx()
        for out in self._tx.admit(bytes(frame)):
            self.inner.send(out)
            self.counters.sent += 1

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        self._flush_tx()
        while True:
            self._rx_ready.extend(self._rx.release())
            if self._rx_ready:
                self.counters.received += 1
                return self._rx_ready.pop(0)
            frame = self.inner.receive(timeout_s)
            timeout_s = 0.0
            if frame is None:
                return None
            self._rx_ready.extend(self._rx.admit(frame))

    def close(self) -> None:
        self.inner.close()
