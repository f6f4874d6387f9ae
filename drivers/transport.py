"""Frame transports: one small interface, several carriers.

A transport moves whole frames (``bytes``). ``send(frame)`` never blocks for long;
``receive(timeout_s)`` returns the next frame or ``None`` after at most ``timeout_s`` seconds
(0 = poll). Every transport counts what it did in ``counters``:

- ``sent``: frames handed to the carrier,
- ``received``: frames returned by ``receive``,
- ``dropped``: frames lost inside the transport (queue overflow, injected drops, send errors),
- ``rejected``: frames the transport refused (wrong size, failed ``accept`` check, a datagram
  from a sender other than the configured remote, garbage bytes skipped while resynchronising
  a byte stream).

Carriers: :class:`UdpTransport` (here), :class:`MemoryTransport` / :func:`memory_pair` (here,
lock-step without threads), :class:`drivers.transport_serial.SerialTransport`,
:class:`drivers.transport_can.CanTransport`, and the fault-injection wrapper
:class:`drivers.transport_faults.FaultyTransport`. All of them are importable from this module.
"""

from __future__ import annotations

import collections
import errno
import select
import socket
import threading
from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

Address = tuple[str, int]
FrameCheck = Callable[[bytes], bool]


class TransportError(OSError):
    """A transport could not be opened or used (bad address, closed, carrier error)."""


@dataclass
class TransportCounters:
    """What a transport did since it was opened (frames, not bytes)."""

    sent: int = 0
    received: int = 0
    dropped: int = 0
    rejected: int = 0

    def as_dict(self) -> dict[str, int]:
        return {"sent": self.sent, "received": self.received, "dropped": self.dropped, "rejected": self.rejected}


@runtime_checkable
class Transport(Protocol):
    """Anything that sends and receives whole frames."""

    counters: TransportCounters

    def send(self, frame: bytes) -> None:
        """Queue one frame for the peer; never blocks for long."""
        ...

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        """The next frame, or None if none arrived within `timeout_s` seconds (0 = poll)."""
        ...

    def close(self) -> None:
        """Release the carrier; further sends raise TransportError."""
        ...


def parse_address(text: str, default_host: str = "127.0.0.1") -> Address:
    """``"HOST:PORT"`` or ``"PORT"`` -> (host, port); raises ValueError naming the bad part."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = default_host, text
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"address {text!r}: port {port_text!r} is not an integer") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"address {text!r}: port {port} is outside 0..65535")
    return (host or default_host, port)


class MemoryTransport:
    """One end of an in-memory link; frames sent here appear at the peer's `receive`.

    No threads needed: `receive(0)` polls a deque. A `receive` with a timeout waits on a condition
    variable, so threaded tests work too. A full inbox drops its oldest frame (counted as dropped
    at the receiver), as a UDP socket buffer would.
    """

    def __init__(self, capacity: int = 256, accept: FrameCheck | None = None) -> None:
        if capacity < 1:
            raise ValueError(f"MemoryTransport: capacity must be >= 1, got {capacity}")
        self.counters = TransportCounters()
        self._inbox: collections.deque[bytes] = collections.deque()
        self._capacity = capacity
        self._accept = accept
        # The lock itself guards the inbox (a C-level context manager); the condition on it is
        # only for receivers that wait, and is notified only when one does (`_waiting`): in
        # lock-step nobody waits, and `Condition.notify` is Python code that runs every send.
        self._lock = threading.RLock()  # reentrant, as the Condition's default lock was
        self._cond = threading.Condition(self._lock)
        self._waiting = 0
        self._peer: MemoryTransport | None = None
        self._closed = False

    def connect(self, peer: "MemoryTransport") -> None:
        self._peer = peer

    def _deliver(self, frame: bytes) -> None:
        with self._lock:
            if self._closed:
                return
            if len(self._inbox) >= self._capacity:
                self._inbox.popleft()
                self.counters.dropped += 1
            self._inbox.append(frame)
            if self._waiting:
                self._cond.notify()

    def send(self, frame: bytes) -> None:
        if self._closed:
            raise TransportError("MemoryTransport.send: transport is closed")
        if self._peer is None:
            raise TransportError("MemoryTransport.send: not connected to a peer")
        self.counters.sent += 1
        self._peer._deliver(bytes(frame))

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        if timeout_s <= 0 and not self._inbox:
            return None  # a poll of an empty inbox needs no lock (deque length reads are atomic)
        with self._lock:
            while True:
                if not self._inbox and timeout_s > 0 and not self._closed:
                    self._waiting += 1
                    try:
                        self._cond.wait(timeout_s)
                    finally:
                        self._waiting -= 1
                    timeout_s = 0.0
                if not self._inbox:
                    return None
                frame = self._inbox.popleft()
                if self._accept is not None and not self._accept(frame):
                    self.counters.rejected += 1
                    continue
                self.counters.received += 1
                return frame

    def pending(self) -> int:
        """Frames waiting in the inbox."""
        with self._lock:
            return len(self._inbox)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._inbox.clear()
            self._cond.notify_all()


def memory_pair(capacity: int = 256) -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected in-memory ends (driver side, controller side)."""
    a, b = MemoryTransport(capacity), MemoryTransport(capacity)
    a.connect(b)
    b.connect(a)
    return a, b


def interface_toward(remote: Address) -> str:
    """The local IPv4 address of the interface the kernel routes `remote` through.

    A connected UDP socket sends nothing: `connect` only chooses the route. Raises
    TransportError when there is no route (the robot's network is not up)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(remote)
        return str(probe.getsockname()[0])
    except OSError as exc:
        raise TransportError(f"no interface reaches {remote[0]}:{remote[1]}: {exc}") from exc
    finally:
        probe.close()


def _resolve(address: Address) -> Address:
    """(host, port) with the host as a dotted IPv4 address, as `recvfrom` reports senders."""
    try:
        return (socket.gethostbyname(address[0]), int(address[1]))
    except OSError as exc:
        raise TransportError(f"UdpTransport: cannot resolve {address[0]!r}: {exc}") from exc


class UdpTransport:
    """Datagram transport: one frame per datagram, non-blocking socket.

    bind: local (host, port); port 0 picks a free one (see `local_address`). None binds the
    interface that routes to `remote` (see `interface_toward`), never every interface: pass
    ("0.0.0.0", port) explicitly to listen everywhere.
    remote: where `send` goes, and the only sender whose datagrams are accepted (others are
    counted as rejected: anyone else on the network could otherwise speak for the robot).
    None with `reply_to_sender=True` answers whoever sent last (a controller stand-in serving
    one client). `frame_sizes`: if given, datagrams of other lengths are rejected and counted.
    """

    def __init__(
        self,
        bind: Address | None = None,
        remote: Address | None = None,
        *,
        reply_to_sender: bool = False,
        frame_sizes: tuple[int, ...] | None = None,
        accept: FrameCheck | None = None,
        max_frame: int = 65535,
    ) -> None:
        if remote is None and not reply_to_sender:
            raise ValueError("UdpTransport: give a remote address or reply_to_sender=True")
        self.counters = TransportCounters()
        self._remote = _resolve(remote) if remote is not None else None
        # Checked on every datagram unless this end serves whoever talks to it.
        self._only_from = None if reply_to_sender else self._remote
        if bind is None:
            if self._remote is None:
                raise ValueError("UdpTransport: give a bind address when there is no remote")
            bind = (interface_toward(self._remote), 0)
        self._reply_to_sender = reply_to_sender
        self._frame_sizes = frame_sizes
        self._accept = accept
        self._max_frame = max_frame
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # No SO_REUSEADDR: for UDP it would let a second process share the port silently.
            self._sock.bind(bind)
        except OSError as exc:
            self._sock.close()
            raise TransportError(f"UdpTransport: cannot bind {bind[0]}:{bind[1]}: {exc}") from exc
        self._sock.setblocking(False)
        self._closed = False

    @property
    def local_address(self) -> Address:
        host, port = self._sock.getsockname()[:2]
        return (host, port)

    @property
    def remote(self) -> Address | None:
        """Where frames go now (the last sender's address with `reply_to_sender`)."""
        return self._remote

    def send(self, frame: bytes) -> None:
        if self._closed:
            raise TransportError("UdpTransport.send: transport is closed")
        if self._remote is None:
            # Nobody has talked to us yet: nowhere to reply to.
            self.counters.dropped += 1
            return
        try:
            self._sock.sendto(frame, self._remote)
            self.counters.sent += 1
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.ENOBUFS, errno.ECONNREFUSED, errno.EWOULDBLOCK):
                self.counters.dropped += 1
                return
            raise TransportError(f"UdpTransport.send to {self._remote}: {exc}") from exc

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        if self._closed:
            return None
        while True:
            try:
                data, sender = self._sock.recvfrom(self._max_frame)
            except BlockingIOError:
                if timeout_s <= 0:
                    return None
                readable, _, _ = select.select([self._sock], [], [], timeout_s)
                timeout_s = 0.0
                if not readable:
                    return None
                continue
            except ConnectionRefusedError:
                # ICMP port unreachable from an earlier send: not a frame, poll again.
                continue
            except OSError as exc:
                if self._closed:
                    return None
                raise TransportError(f"UdpTransport.receive: {exc}") from exc
            if self._only_from is not None and (sender[0], sender[1]) != self._only_from:
                self.counters.rejected += 1
                continue
            if self._frame_sizes is not None and len(data) not in self._frame_sizes:
                self.counters.rejected += 1
                continue
            if self._accept is not None and not self._accept(data):
                self.counters.rejected += 1
                continue
            if self._reply_to_sender:
                self._remote = (sender[0], sender[1])
            self.counters.received += 1
            return data

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._sock.close()
