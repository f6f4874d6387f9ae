"""Serial transport (pyserial) with a byte-stream frame finder.

Opened by URL through ``serial.serial_for_url``, so ``loop://``, a pty path and
``/dev/ttyUSB0`` all work. A byte stream has no frame boundaries: :class:`FrameFinder` finds
frames by their head bytes and fixed length, and resynchronises after garbage by dropping bytes
up to the next head (and, when a frame fails its check, one byte past the false head).
"""

from __future__ import annotations

import time
from typing import Callable

from drivers.transport import FrameCheck, TransportCounters, TransportError


class FrameFinder:
    """Splits a byte stream into fixed-length frames that start with `head`.

    `accept(frame)` (e.g. a CRC check) tells a real frame from a head pattern that occurred
    inside garbage; a rejected candidate costs one byte and the search goes on. Counts skipped
    garbage runs and rejected candidates in `rejected`.
    """

    def __init__(self, head: bytes, length: int, accept: FrameCheck | None = None, max_buffer: int = 4096) -> None:
        if not head or length < len(head):
            raise ValueError(f"FrameFinder: need a non-empty head shorter than length, got {head!r}, {length}")
        self.head = bytes(head)
        self.length = length
        self._accept = accept
        self._buf = bytearray()
        self._max_buffer = max(max_buffer, 2 * length)
        self.rejected = 0

    def feed(self, data: bytes) -> None:
        self._buf.extend(data)
        if len(self._buf) > self._max_buffer:
            # Keep the tail only: a frame never spans more than `length` bytes.
            del self._buf[: len(self._buf) - self.length]
            self.rejected += 1

    def next_frame(self) -> bytes | None:
        """The next complete frame in the buffer, or None until more bytes arrive."""
        while True:
            start = self._buf.find(self.head)
            if start < 0:
                # Keep a possible partial head at the end.
                keep = len(self.head) - 1
                if len(self._buf) > keep:
                    self.rejected += 1
                    del self._buf[: len(self._buf) - keep]
                return None
            if start > 0:
                self.rejected += 1
                del self._buf[:start]
            if len(self._buf) < self.length:
                return None
            frame = bytes(self._buf[: self.length])
            if self._accept is not None and not self._accept(frame):
                self.rejected += 1
                del self._buf[:1]
                continue
            del self._buf[: self.length]
            return frame

    @property
    def buffered(self) -> int:
        return len(self._buf)


class SerialTransport:
    """Frames over a serial line. Sends raw frames; receives frames found by `FrameFinder`.

    url: anything ``serial.serial_for_url`` opens (``loop://``, ``/dev/pts/3``, ``/dev/ttyUSB0``).
    rx_head / rx_length: head bytes and total length of the frames this end receives
    (a GO-M8010-6 driver receives 16-byte replies, its stand-in 17-byte commands).
    """

    def __init__(
        self,
        url: str,
        rx_head: bytes,
        rx_length: int,
        *,
        baudrate: int = 4_000_000,
        accept: FrameCheck | None = None,
        serial_factory: Callable[..., object] | None = None,
    ) -> None:
        import serial  # pyserial

        factory = serial_factory or serial.serial_for_url
        try:
            self._port = factory(url, baudrate=baudrate, bytesize=8, parity="N", stopbits=1, timeout=0, rtscts=False)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TransportError(f"SerialTransport: cannot open {url!r}: {exc}") from exc
        self.url = url
        self.counters = TransportCounters()
        self._finder = FrameFinder(rx_head, rx_length, accept)
        self._closed = False

    def send(self, frame: bytes) -> None:
        if self._closed:
            raise TransportError(f"SerialTransport.send: {self.url} is closed")
        try:
            self._port.write(frame)  # type: ignore[attr-defined]
            self.counters.sent += 1
        except Exception as exc:  # pyserial raises SerialException / OSError / SerialTimeoutException
            self.counters.dropped += 1
            raise TransportError(f"SerialTransport.send on {self.url}: {exc}") from exc

    def _read_available(self, timeout_s: float) -> None:
        """Read what is waiting; if nothing is and `timeout_s` > 0, block up to that for a byte."""
        port = self._port
        waiting = port.in_waiting  # type: ignore[attr-defined]
        if waiting == 0 and timeout_s <= 0:
            return
        port.timeout = 0 if waiting else timeout_s  # type: ignore[attr-defined]
        data = port.read(waiting or 1)  # type: ignore[attr-defined]
        more = port.in_waiting if data else 0  # type: ignore[attr-defined]
        if more:
            port.timeout = 0  # type: ignore[attr-defined]
            data += port.read(more)  # type: ignore[attr-defined]
        if data:
            self._finder.feed(data)

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        if self._closed:
            return None
        before = self._finder.rejected
        deadline = time.monotonic() + max(timeout_s, 0.0)
        try:
            frame = self._finder.next_frame()
            while frame is None:
                remaining = deadline - time.monotonic()
                waiting = self._port.in_waiting  # type: ignore[attr-defined]
                if waiting == 0 and remaining <= 0:
                    break
                self._read_available(remaining)
                frame = self._finder.next_frame()
        except Exception as exc:  # pyserial raises SerialException / OSError
            raise TransportError(f"SerialTransport.receive on {self.url}: {exc}") from exc
        finally:
            self.counters.rejected += self._finder.rejected - before
        if frame is not None:
            self.counters.received += 1
        return frame

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._port.close()  # type: ignore[attr-defined]
