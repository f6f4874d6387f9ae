"""Transports: UDP on 127.0.0.1, serial over loop:// and a pty, CAN on the virtual bus, the
in-memory pair, and the seeded fault injector."""

from __future__ import annotations

import os
import pty
import tty

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.clock import SimClock
from drivers.codecs import gom8010
from drivers.transport import (
    MemoryTransport,
    Transport,
    TransportError,
    UdpTransport,
    memory_pair,
    parse_address,
)
from drivers.transport_can import CanTransport
from drivers.transport_faults import FaultConfig, FaultyTransport
from drivers.transport_serial import FrameFinder, SerialTransport

CMD = gom8010.encode_command(gom8010.GoCommand(motor_id=1, tau=0.5, q=1.0, kp=0.2))


def test_memory_pair_delivers_in_order_without_threads() -> None:
    a, b = memory_pair()
    for i in range(3):
        a.send(bytes([i]))
    assert [b.receive(), b.receive(), b.receive(), b.receive()] == [b"\x00", b"\x01", b"\x02", None]
    assert a.counters.sent == 3 and b.counters.received == 3
    assert isinstance(a, Transport)


def test_memory_inbox_overflow_drops_oldest_and_counts() -> None:
    a, b = memory_pair(capacity=2)
    for i in range(5):
        a.send(bytes([i]))
    assert b.counters.dropped == 3
    assert [b.receive(), b.receive()] == [b"\x03", b"\x04"]


def test_memory_send_after_close_raises() -> None:
    a, _ = memory_pair()
    a.close()
    with pytest.raises(TransportError, match="closed"):
        a.send(b"x")


def test_udp_loopback_with_reply_to_sender() -> None:
    server = UdpTransport(("127.0.0.1", 0), reply_to_sender=True, frame_sizes=(17,))
    client = UdpTransport(("127.0.0.1", 0), server.local_address)
    try:
        server.send(b"nobody yet")  # no peer known: dropped, not an error
        assert server.counters.dropped == 1
        client.send(CMD)
        client.send(b"short")  # wrong size: rejected at the server
        client.send(CMD)
        assert server.receive(1.0) == CMD
        assert server.receive(1.0) == CMD
        assert server.counters.rejected == 1
        server.send(b"reply")
        assert client.receive(1.0) == b"reply"
        assert client.receive(0.0) is None
        assert server.remote == client.local_address
    finally:
        server.close()
        client.close()


def test_udp_bind_conflict_is_a_clear_error() -> None:
    first = UdpTransport(("127.0.0.1", 0), ("127.0.0.1", 9))
    try:
        port = first.local_address[1]
        with pytest.raises(TransportError, match=f"127.0.0.1:{port}"):
            UdpTransport(("127.0.0.1", port), ("127.0.0.1", 9))
    finally:
        first.close()


def test_parse_address() -> None:
    assert parse_address("192.168.123.220:8082") == ("192.168.123.220", 8082)
    assert parse_address("8090") == ("127.0.0.1", 8090)
    with pytest.raises(ValueError, match="port 'x'"):
        parse_address("host:x")


def test_serial_loop_url_finds_frames_after_garbage() -> None:
    port = SerialTransport("loop://", gom8010.CMD_HEAD, gom8010.CMD_SIZE, accept=gom8010.is_valid_command)
    try:
        port.send(b"\x00\x13\xfe\x99garbage\xfe")  # garbage including a false head
        port.send(CMD)
        port.send(CMD[:5])  # a partial frame waits for the rest
        assert port.receive(0.5) == CMD
        assert port.receive(0.0) is None
        port.send(CMD[5:])
        assert port.receive(0.5) == CMD
        assert port.counters.rejected >= 1 and port.counters.received == 2
    finally:
        port.close()


def test_serial_over_a_pty() -> None:
    master, slave = pty.openpty()
    tty.setraw(slave)
    port = SerialTransport(os.ttyname(slave), gom8010.REPLY_HEAD, gom8010.REPLY_SIZE, accept=gom8010.is_valid_reply)
    try:
        reply = gom8010.encode_reply(gom8010.GoReply(motor_id=1, q=0.25, temperature=40))
        os.write(master, b"\x01\x02" + reply[:7])
        assert port.receive(0.05) is None
        os.write(master, reply[7:] + reply)
        assert port.receive(1.0) == reply
        assert port.receive(1.0) == reply
        port.send(CMD)
        assert os.read(master, 64) == CMD
    finally:
        port.close()
        os.close(master)
        os.close(slave)


def test_serial_bad_url_is_a_clear_error() -> None:
    with pytest.raises(TransportError, match="/dev/does-not-exist"):
        SerialTransport("/dev/does-not-exist", b"\xfd\xee", 16)


@settings(max_examples=60)
@given(st.lists(st.one_of(st.binary(max_size=20), st.just(CMD)), max_size=12))
def test_frame_finder_returns_exactly_the_valid_frames(chunks: list[bytes]) -> None:
    finder = FrameFinder(gom8010.CMD_HEAD, gom8010.CMD_SIZE, gom8010.is_valid_command)
    found = []
    for chunk in chunks:
        finder.feed(chunk)
        while (frame := finder.next_frame()) is not None:
            found.append(frame)
    # Every frame found is valid; every whole CMD chunk is found (garbage cannot hide a valid frame
    # unless the garbage itself completes into one, which the CRC makes vanishingly unlikely).
    assert all(gom8010.is_valid_command(f) for f in found)
    assert len(found) >= sum(1 for c in chunks if c == CMD) - 0


def test_can_virtual_bus_filters_by_id() -> None:
    driver = CanTransport("geff-test-1", "virtual", tx_id=0x01, rx_ids=(0x00,))
    motor = CanTransport("geff-test-1", "virtual", tx_id=0x00, rx_ids=(0x01,))
    other = CanTransport("geff-test-1", "virtual", tx_id=0x07)
    try:
        driver.send(b"\xff" * 7 + b"\xfc")
        assert motor.receive(1.0) == b"\xff" * 7 + b"\xfc"
        other.send(b"\x01\x02")  # id 7: not for the driver
        motor.send(b"\x01\x7f\xff\x7f\xf7\xff")
        assert driver.receive(1.0) == b"\x01\x7f\xff\x7f\xf7\xff"
        assert driver.receive(0.0) is None
        with pytest.raises(ValueError, match="<= 8 bytes"):
            driver.send(bytes(9))
    finally:
        for t in (driver, motor, other):
            t.close()


def _pump(n: int, config: FaultConfig, seed: int) -> tuple[list[bytes], FaultyTransport]:
    clock = SimClock()
    a, b = memory_pair(capacity=4096)
    faulty = FaultyTransport(a, clock, tx=config, seed=seed)
    got = []
    for i in range(n):
        faulty.send(i.to_bytes(4, "little"))
        clock.advance(0.002)
        faulty.receive()  # lets held frames out
        while (frame := b.receive()) is not None:
            got.append(frame)
    clock.advance(1.0)
    faulty.send(b"end!")
    while (frame := b.receive()) is not None:
        got.append(frame)
    return got, faulty


def test_fault_injection_is_seeded_and_does_what_it_says() -> None:
    config = FaultConfig(drop=0.1, delay=0.1, duplicate=0.1, corrupt=0.1)
    got1, f1 = _pump(2000, config, seed=7)
    got2, _ = _pump(2000, config, seed=7)
    got3, _ = _pump(2000, config, seed=8)
    assert got1 == got2 and got1 != got3
    injected = f1.injected
    for kind in ("dropped", "tx_delayed", "tx_duplicated", "tx_corrupted"):
        assert 120 < injected[kind] < 300, (kind, injected)
    clean = [i.to_bytes(4, "little") for i in range(2000)]
    # Corrupted copies arrive (some flips land on another valid index, so fewer than injected).
    assert sum(1 for f in got1 if f not in set(clean) and f != b"end!") >= 80
    indices = [int.from_bytes(f, "little") for f in got1 if f in clean]
    assert indices != sorted(indices)  # delays reorder


def test_fault_injection_on_receive_side() -> None:
    clock = SimClock()
    a, b = memory_pair()
    faulty = FaultyTransport(b, clock, rx=FaultConfig(drop=1.0), seed=1)
    a.send(b"x")
    assert faulty.receive() is None and faulty.counters.dropped == 1


def test_fault_config_validates_probabilities() -> None:
    with pytest.raises(ValueError, match="drop"):
        FaultConfig(drop=1.5)


def test_memory_transport_accept_filter_counts_rejections() -> None:
    rx = MemoryTransport(accept=lambda f: f.startswith(b"ok"))
    tx = MemoryTransport()
    tx.connect(rx)
    tx.send(b"bad")
    tx.send(b"ok1")
    assert rx.receive() == b"ok1" and rx.counters.rejected == 1
