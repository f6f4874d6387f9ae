"""CAN transport over python-can (any interface: socketcan, pcan, ..., `virtual` in tests).

A CAN frame is an arbitration id plus up to 8 data bytes. This transport is bound to one
peer: `send(data)` goes out with `tx_id`, and `receive` returns the data of frames whose id is in
`rx_ids` (all ids when None). That keeps the Transport interface (bytes in, bytes out) for
per-device drivers such as an MIT-mode motor.
"""

from __future__ import annotations

import time
from typing import Any

from drivers.transport import FrameCheck, TransportCounters, TransportError


class CanTransport:
    """Frames of <= 8 bytes over a python-can bus.

    interface / channel: as for ``can.Bus`` (e.g. ``"socketcan", "can0"`` or ``"virtual", "bus0"``).
    tx_id: arbitration id used for sends. rx_ids: ids accepted on receive (None = any).
    bus: an already opened ``can.BusABC`` to use instead (then `interface`/`channel` are ignored).
    """

    def __init__(
        self,
        channel: str = "can0",
        interface: str = "socketcan",
        *,
        tx_id: int,
        rx_ids: tuple[int, ...] | None = None,
        extended_id: bool = False,
        accept: FrameCheck | None = None,
        bus: Any = None,
        **bus_kwargs: Any,
    ) -> None:
        import can

        self._can = can
        limit = 0x1FFFFFFF if extended_id else 0x7FF
        if not 0 <= tx_id <= limit:
            raise ValueError(f"CanTransport: tx_id {tx_id:#x} is outside 0..{limit:#x}")
        try:
            self._bus = bus if bus is not None else can.Bus(channel=channel, interface=interface, **bus_kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise TransportError(f"CanTransport: cannot open {interface}:{channel}: {exc}") from exc
        self._owns_bus = bus is None
        self.tx_id = tx_id
        self.rx_ids = None if rx_ids is None else frozenset(rx_ids)
        self._extended = extended_id
        self._accept = accept
        self.counters = TransportCounters()
        self.last_rx_id: int | None = None
        self._closed = False

    def send(self, frame: bytes) -> None:
        if self._closed:
            raise TransportError("CanTransport.send: transport is closed")
        if len(frame) > 8:
            raise ValueError(f"CanTransport.send: a classic CAN frame holds <= 8 bytes, got {len(frame)}")
        message = self._can.Message(arbitration_id=self.tx_id, data=bytes(frame), is_extended_id=self._extended)
        try:
            self._bus.send(message, timeout=0.01)
            self.counters.sent += 1
        except self._can.CanError:
            self.counters.dropped += 1

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        if self._closed:
            return None
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            remaining = max(deadline - time.monotonic(), 0.0)
            try:
                message = self._bus.recv(timeout=remaining)
            except self._can.CanError as exc:
                raise TransportError(f"CanTransport.receive: {exc}") from exc
            if message is None:
                return None
            if message.is_error_frame or message.is_remote_frame:
                self.counters.rejected += 1
                continue
            if self.rx_ids is not None and message.arbitration_id not in self.rx_ids:
                continue  # another device's traffic on a shared bus: not ours, not an error
            data = bytes(message.data)
            if self._accept is not None and not self._accept(data):
                self.counters.rejected += 1
                continue
            self.last_rx_id = message.arbitration_id
            self.counters.received += 1
            return data

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self._owns_bus:
                self._bus.shutdown()
