"""Motor-bus drivers: GO-M8010-6 over serial (in-memory, a pty, with corruption) and an MIT-mode
actuator over python-can's virtual bus, each against its stand-in."""

from __future__ import annotations

import os
import pty
import tty

import pytest

from drivers.clock import SimClock
from drivers.codecs import gom8010 as go
from drivers.codecs import mit
from drivers.messages import DriverFaultError, FaultKind, LimitError
from drivers.motor import GoM8010Config, GoM8010Motor, MitConfig, MitMotor
from drivers.transport import TransportCounters, memory_pair
from drivers.transport_can import CanTransport
from drivers.transport_faults import FaultConfig, FaultyTransport
from drivers.transport_serial import FrameFinder, SerialTransport
from sim.standin_motors import GoM8010StandIn, MitMotorStandIn

DT = 0.002


class PtyMaster:
    """The motor's end of a pty, as a Transport (test plumbing)."""

    def __init__(self, fd: int) -> None:
        os.set_blocking(fd, False)
        self.fd = fd
        self.counters = TransportCounters()
        self._finder = FrameFinder(go.CMD_HEAD, go.CMD_SIZE, go.is_valid_command)

    def send(self, frame: bytes) -> None:
        os.write(self.fd, frame)
        self.counters.sent += 1

    def receive(self, timeout_s: float = 0.0) -> bytes | None:
        try:
            self._finder.feed(os.read(self.fd, 4096))
        except BlockingIOError:
            pass
        return self._finder.next_frame()

    def close(self) -> None:
        pass


def lockstep(clock: SimClock, *parts, n: int) -> None:  # type: ignore[no-untyped-def]
    for _ in range(n):
        clock.advance(DT)
        for part in parts:
            part.step()


def test_gom8010_reaches_a_position_with_gear_ratio_on_the_wire() -> None:
    clock = SimClock()
    a, b = memory_pair()
    motor = GoM8010Motor(a, clock, GoM8010Config(motor_id=2))
    standin = GoM8010StandIn(b, clock, motor_id=2)
    lockstep(clock, motor, standin, n=3)
    for _ in range(300):
        motor.command(q=1.0, kp=20.0, kd=0.5)
        lockstep(clock, motor, standin, n=1)
    assert motor.state.q == pytest.approx(1.0, abs=1e-3)
    assert standin.motor.q == pytest.approx(6.33, abs=1e-2)  # rotor side on the wire
    cmd = standin.last_command
    assert cmd.q == pytest.approx(6.33, abs=1e-3) and cmd.kp == pytest.approx(20.0 / 6.33**2, abs=1e-3)
    assert motor.fault is None


def test_gom8010_command_limits_are_errors() -> None:
    motor = GoM8010Motor(memory_pair()[0], SimClock(), GoM8010Config(q_limits=(-1.0, 1.0)))
    with pytest.raises(LimitError, match="q = 2.0"):
        motor.command(q=2.0)
    with pytest.raises(LimitError, match="tau"):
        motor.command(tau=100.0)
    with pytest.raises(LimitError, match="finite"):
        motor.command(q=float("nan"))


def test_gom8010_stale_command_becomes_damping_and_silence_is_a_fault() -> None:
    clock = SimClock()
    a, b = memory_pair()
    motor = GoM8010Motor(a, clock)
    standin = GoM8010StandIn(b, clock)
    motor.command(q=0.5, kp=10.0)
    lockstep(clock, motor, standin, n=150)  # 0.3 s > command timeout
    assert motor.last_command.kp == 0.0 and motor.last_command.kd > 0.0 and motor.last_command.tau == 0.0
    assert motor.stats.command_timeouts == 1 and motor.fault is None
    standin.faults.silent = True
    lockstep(clock, motor, standin, n=30)
    assert motor.fault is not None and motor.fault.kind == FaultKind.STATE_TIMEOUT
    with pytest.raises(DriverFaultError):
        motor.command(q=0.0)


@pytest.mark.parametrize(
    "error,kind", [(1, FaultKind.OVER_TEMPERATURE), (2, FaultKind.MOTOR_ERROR), (4, FaultKind.MOTOR_ERROR)]
)
def test_gom8010_error_codes_fault(error: int, kind: FaultKind) -> None:
    clock = SimClock()
    a, b = memory_pair()
    motor = GoM8010Motor(a, clock)
    standin = GoM8010StandIn(b, clock)
    standin.faults.error = error
    lockstep(clock, motor, standin, n=3)
    assert motor.fault is not None and motor.fault.kind == kind
    assert motor.last_command.kp == 0.0  # damping


def test_gom8010_over_a_pty_with_ten_percent_corruption() -> None:
    master, slave = pty.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    clock = SimClock()
    serial_end = SerialTransport(os.ttyname(slave), go.REPLY_HEAD, go.REPLY_SIZE, accept=go.is_valid_reply)
    faults = FaultConfig(drop=0.1, corrupt=0.1, duplicate=0.1)
    motor = GoM8010Motor(FaultyTransport(serial_end, clock, tx=faults, rx=faults, seed=3), clock,
                         GoM8010Config(motor_id=1, state_timeout_s=0.2))  # fmt: skip
    motor_end = PtyMaster(master)
    standin = GoM8010StandIn(motor_end, clock, motor_id=1)
    try:
        for _ in range(400):
            motor.command(q=-0.8, kp=15.0, kd=0.3)
            lockstep(clock, motor, standin, n=1)
        assert motor.fault is None
        assert motor.state.q == pytest.approx(-0.8, abs=1e-3)
        # Corrupted commands were skipped by the motor end's frame finder (CRC), corrupted
        # replies rejected by the driver's codec.
        assert motor_end._finder.rejected > 0 and motor.stats.frames_rejected > 0
    finally:
        motor.close()
        os.close(master)
        os.close(slave)


def test_mit_motor_over_the_virtual_can_bus() -> None:
    clock = SimClock()
    ranges = mit.MitRanges(p_max=12.5, v_max=30.0, t_max=12.0)
    driver_bus = CanTransport("geff-mit-1", "virtual", tx_id=0x03, rx_ids=(0x00,))
    motor_bus = CanTransport("geff-mit-1", "virtual", tx_id=0x00, rx_ids=(0x03,))
    motor = MitMotor(driver_bus, clock, MitConfig(motor_id=3, ranges=ranges))
    standin = MitMotorStandIn(motor_bus, clock, motor_id=3, ranges=ranges)
    try:
        with pytest.raises(LimitError, match="enable"):
            motor.command(q=0.5, kp=50.0, kd=1.0)
        motor.enable()
        lockstep(clock, motor, standin, n=2)
        assert standin.enabled
        for _ in range(200):
            motor.command(q=0.5, kp=50.0, kd=1.0)
            lockstep(clock, motor, standin, n=1)
        assert motor.state.q == pytest.approx(0.5, abs=2 * 25.0 / 65535)
        with pytest.raises(LimitError, match="tau"):
            motor.command(tau=20.0)
        standin.faults.silent = True
        lockstep(clock, motor, standin, n=30)
        assert motor.fault is not None and motor.fault.kind == FaultKind.STATE_TIMEOUT
        assert mit.decode_command(motor.last_frame, ranges).kp == 0.0  # damping while faulted
    finally:
        motor.close()
        standin.step()
        assert not standin.enabled  # close() exits motor mode
        standin.close()
