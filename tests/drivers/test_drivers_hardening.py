"""Only the robot may speak for the robot: sender filtering, binding, the B1's plausibility
filter and staleness, `walk`'s mode check, and stand-ins that refuse non-finite commands."""

from __future__ import annotations

import json
import math
import socket
import struct
from dataclasses import replace

import numpy as np
import pytest
from drivers_lockstep import LockStep, RecordingTransport
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.b1 import B1Base, B1Config
from drivers.clock import SimClock
from drivers.codecs import b1 as b1c
from drivers.codecs import z1 as z1c
from drivers.codecs.crc import unitree_crc32
from drivers.messages import FaultKind
from drivers.transport import UdpTransport, memory_pair
from executive.cli import main
from sim.kinematic_plant import KinematicArmPlant, KinematicBasePlant
from sim.standins import B1HighLevelController, Z1Controller

NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def _udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def select_wait(link: UdpTransport) -> None:
    """Up to 10 ms for a datagram to be readable (without consuming it)."""
    import select

    select.select([link._sock], [], [], 0.01)  # noqa: SLF001 - the test waits on the socket itself


def _receive_soon(link: UdpTransport) -> bytes | None:
    return link.receive(0.5)


# ------------------------------------------------------------------ transport


def test_udp_accepts_datagrams_only_from_the_configured_remote() -> None:
    robot, spoofer = _udp_socket(), _udp_socket()
    link = UdpTransport(("127.0.0.1", 0), robot.getsockname())
    try:
        spoofer.sendto(b"forged", link.local_address)
        robot.sendto(b"genuine", link.local_address)
        assert _receive_soon(link) == b"genuine"
        assert link.counters.rejected == 1 and link.counters.received == 1
    finally:
        link.close()
        robot.close()
        spoofer.close()


def test_udp_checks_the_remote_port_too() -> None:
    robot, same_host_other_port = _udp_socket(), _udp_socket()
    link = UdpTransport(("127.0.0.1", 0), robot.getsockname())
    try:
        same_host_other_port.sendto(b"forged", link.local_address)
        assert link.receive(0.2) is None
        assert link.counters.rejected == 1
    finally:
        link.close()
        robot.close()
        same_host_other_port.close()


def test_udp_remote_given_by_name_is_matched_by_address() -> None:
    robot = _udp_socket()
    link = UdpTransport(("127.0.0.1", 0), ("localhost", robot.getsockname()[1]))
    try:
        robot.sendto(b"genuine", link.local_address)
        assert _receive_soon(link) == b"genuine"
    finally:
        link.close()
        robot.close()


def test_udp_binds_the_interface_that_reaches_the_remote_not_every_interface() -> None:
    from drivers.transport import interface_toward

    robot = _udp_socket()
    link = UdpTransport(remote=robot.getsockname())
    try:
        assert link.local_address[0] == "127.0.0.1"
        assert interface_toward(("127.0.0.1", 9)) == "127.0.0.1"
    finally:
        link.close()
        robot.close()


# ------------------------------------------------------------------ B1 plausibility


def _rig(clock: SimClock) -> LockStep:
    a, b = memory_pair()
    wire = RecordingTransport(a, clock)
    plant = KinematicBasePlant()
    return LockStep(clock, B1Base(wire, clock, B1Config()), B1HighLevelController(b, plant, clock), plant, wire)


def _forge(state: b1c.HighState) -> bytes:
    return b1c.encode_high_state(state)


SENTINEL = 1234.5  # exact in float32, and nowhere else in the test frames


def _with_crc(frame: bytearray, cover: int, crc_at: int) -> bytes:
    frame[crc_at : crc_at + 4] = unitree_crc32(bytes(frame[:cover])).to_bytes(4, "little")
    return bytes(frame)


def _forge_float(state_with_sentinel: b1c.HighState, value: float) -> bytes:
    """A valid-CRC HighState whose one SENTINEL float is `value` (the encoder refuses NaN:
    a forger does not use it)."""
    frame = bytearray(_forge(state_with_sentinel))
    at = frame.find(struct.pack("<f", SENTINEL))
    assert at > 0 and frame.count(struct.pack("<f", SENTINEL)) == 1
    frame[at : at + 4] = struct.pack("<f", value)
    return _with_crc(frame, 1132, 1135)


FLOAT_FIELDS = {
    "position": lambda s, v: replace(s, position=(v, 0.0, 0.0)),
    "velocity": lambda s, v: replace(s, velocity=(0.0, v, 0.0)),
    "yaw_speed": lambda s, v: replace(s, yaw_speed=v),
    "body_height": lambda s, v: replace(s, body_height=v),
    "progress": lambda s, v: replace(s, progress=v),
    "rpy": lambda s, v: replace(s, imu=replace(s.imu, rpy=(0.0, 0.0, v))),
    "quaternion": lambda s, v: replace(s, imu=replace(s.imu, quaternion=(v, 0.0, 0.0, 0.0))),
    "gyroscope": lambda s, v: replace(s, imu=replace(s.imu, gyroscope=(v, 0.0, 0.0))),
    "accelerometer": lambda s, v: replace(s, imu=replace(s.imu, accelerometer=(0.0, 0.0, v))),
}


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(sorted(FLOAT_FIELDS)), value=NON_FINITE)
def test_b1_refuses_non_finite_state(field: str, value: float) -> None:
    base_a, base_b = memory_pair()
    clock = SimClock()
    base = B1Base(base_a, clock, B1Config())
    good = b1c.HighState(body_height=0.58, bms=b1c.BmsState(soc=80))
    base_b.send(_forge(good))
    base.step()
    assert base.state is not None
    base_b.send(_forge_float(FLOAT_FIELDS[field](good, SENTINEL), value))
    clock.advance(0.002)
    base.step()
    assert base.stats.frames_rejected == 1 and base.last_rejection is not None
    assert math.isfinite(base.state.x) and base.state_age() == pytest.approx(0.002)


@pytest.mark.parametrize(
    "field,value",
    [
        ("position", 5.0e5),
        ("velocity", 40.0),
        ("yaw_speed", 100.0),
        ("body_height", 7.0),
        ("body_height", -0.1),
        ("rpy", 10.0),
        ("gyroscope", 1000.0),
        ("accelerometer", 5000.0),
    ],
)
def test_b1_refuses_impossible_state(field: str, value: float) -> None:
    a, b = memory_pair()
    base = B1Base(a, SimClock(), B1Config())
    b.send(_forge(FLOAT_FIELDS[field](b1c.HighState(body_height=0.58), value)))
    base.step()
    assert base.state is None and base.stats.frames_rejected == 1 and field in base.last_rejection


def test_b1_refuses_an_unknown_mode_and_an_impossible_battery() -> None:
    a, b = memory_pair()
    base = B1Base(a, SimClock(), B1Config())
    b.send(_forge(b1c.HighState(mode=3)))  # there is no mode 3 on the B1
    b.send(_forge(b1c.HighState(bms=b1c.BmsState(soc=250))))
    base.step()
    assert base.state is None and base.stats.frames_rejected == 2


def test_implausible_states_count_as_missing_and_fault_the_watchdog() -> None:
    clock = SimClock()
    a, b = memory_pair()
    base = B1Base(a, clock, B1Config())
    b.send(_forge(b1c.HighState(body_height=0.58)))
    base.step()
    for _ in range(60):  # 120 ms of NaN states: the state watchdog sees nothing
        clock.advance(0.002)
        b.send(_forge_float(b1c.HighState(body_height=SENTINEL), math.nan))
        base.step()
    assert base.fault is not None and base.fault.kind == FaultKind.STATE_TIMEOUT


def test_a_frozen_stand_in_faults_and_a_live_one_does_not() -> None:
    rig = _rig(SimClock())
    rig.run_for(1.0)
    assert rig.driver.fault is None
    rig.controller.faults.frozen = True
    rig.run_for(4.0)
    assert rig.driver.fault is not None and rig.driver.fault.kind == FaultKind.STATE_TIMEOUT


def test_rejected_counts_include_size_rejections() -> None:
    robot = _udp_socket()
    link = UdpTransport(("127.0.0.1", 0), robot.getsockname(), frame_sizes=(b1c.HIGH_STATE_SIZE,))
    base = B1Base(link, SimClock(), B1Config())
    try:
        robot.sendto(b"\xfe\xef" + bytes(100), link.local_address)
        robot.sendto(_forge(b1c.HighState(mode=3)), link.local_address)
        for _ in range(50):  # until the kernel has handed over both datagrams
            base.step()
            if base.frames_rejected >= 2:
                break
            select_wait(link)
        assert base.frames_rejected == 2
    finally:
        base.close(0)
        robot.close()


# ------------------------------------------------------------------ stand-ins


def test_b1_stand_in_refuses_a_nan_velocity_command() -> None:
    clock = SimClock()
    a, b = memory_pair()
    plant = KinematicBasePlant()
    controller = B1HighLevelController(b, plant, clock)
    cmd = b1c.HighCmd(mode=b1c.B1Mode.WALK, velocity=(SENTINEL, 0.0))
    frame = bytearray(b1c.encode_high_cmd(cmd))
    at = frame.find(struct.pack("<f", SENTINEL))
    frame[at : at + 4] = struct.pack("<f", math.nan)
    a.send(_with_crc(frame, 140, 141))  # one valid-CRC HighCmd with a NaN velocity
    controller.step()
    a.send(b1c.encode_high_cmd(replace(cmd, velocity=(0.3, 0.0))))
    for _ in range(100):
        clock.advance(0.002)
        controller.step()
        plant.advance(0.002)
    assert controller.commands_rejected == 1
    assert all(math.isfinite(v) for v in plant.pose()) and plant.pose()[0] > 0.0


def test_z1_stand_in_refuses_non_finite_commands() -> None:
    clock = SimClock()
    a, b = memory_pair()
    plant = KinematicArmPlant(np.zeros(7))
    controller = Z1Controller(b, plant, clock)
    joints = (z1c.JointCmd(pos=SENTINEL),) + (z1c.JointCmd(),) * 6
    frame = bytearray(
        z1c.encode_send_cmd(z1c.SendCmd(state=z1c.ArmFSM.JOINTCTRL, track=1, payload=z1c.JointCmds(joints)))
    )
    fmt = "<d" if frame.find(struct.pack("<d", SENTINEL)) >= 0 else "<f"
    at = frame.find(struct.pack(fmt, SENTINEL))
    frame[at : at + struct.calcsize(fmt)] = struct.pack(fmt, math.nan)  # the Z1 protocol has no checksum
    a.send(bytes(frame))
    controller.step()
    assert controller.commands_rejected == 1 and controller.fsm == z1c.ArmFSM.PASSIVE
    assert np.all(np.isfinite(plant.joint_positions()))


# ------------------------------------------------------------------ geff hw


@pytest.fixture
def standin():  # type: ignore[no-untyped-def]
    controller = B1HighLevelController.over_udp(("127.0.0.1", 0)).start()
    yield controller
    controller.close()


def _run(capsys, *argv: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _free_port() -> int:
    sock = _udp_socket()
    port = sock.getsockname()[1]
    sock.close()
    return port


def test_hw_status_ignores_a_spoofer_when_the_robot_is_silent(capsys) -> None:  # type: ignore[no-untyped-def]
    import threading

    port, silent = _free_port(), _udp_socket()  # nothing answers at `silent`
    spoofer, stop = _udp_socket(), threading.Event()
    forged = _forge(b1c.HighState(position=(42.0, 0.0, 0.0), body_height=0.58))

    def forge() -> None:  # valid-CRC states at the client's port, from an address that is not the robot's
        while not stop.wait(0.002):
            spoofer.sendto(forged, ("127.0.0.1", port))

    thread = threading.Thread(target=forge, daemon=True)
    thread.start()
    try:
        code, out, err = _run(capsys, "hw", "b1", "status", "--remote", "127.0.0.1:%d" % silent.getsockname()[1],
                              "--local", str(port), "--timeout", "0.3")  # fmt: skip
        assert code == 1 and "42.0" not in out and "no HighState" in err
    finally:
        stop.set()
        thread.join(1.0)
        spoofer.close()
        silent.close()


def test_hw_walk_fails_when_walk_is_never_reached(capsys, standin) -> None:  # type: ignore[no-untyped-def]
    standin.faults.ignore_commands = True  # it keeps reporting IDLE
    address = "127.0.0.1:%d" % standin.transport.local_address[1]
    code, out, err = _run(capsys, "hw", "b1", "walk", "--remote", address, "--local", "0", "--vx", "0.5",
                          "--duration", "1.0")  # fmt: skip
    assert code == 1 and "did not report WALK" in err and out == ""


def test_hw_status_output_is_strict_json(capsys, standin) -> None:  # type: ignore[no-untyped-def]
    address = "127.0.0.1:%d" % standin.transport.local_address[1]
    code, out, err = _run(capsys, "hw", "b1", "status", "--remote", address, "--local", "0")
    assert code == 0, err
    json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))


@pytest.mark.parametrize("flag", ["--vx", "--vy", "--wz"])
def test_hw_walk_refuses_non_finite_velocities(capsys, flag: str) -> None:  # type: ignore[no-untyped-def]
    code, _, err = _run(capsys, "hw", "b1", "walk", "--remote", "127.0.0.1:9", "--local", "0", flag, "nan",
                        "--duration", "1")  # fmt: skip
    assert code == 2 and "finite" in err


def test_hw_status_counts_wrong_size_frames_from_the_robot_as_rejected(capsys) -> None:  # type: ignore[no-untyped-def]
    import re
    import threading

    port, robot, stop = _free_port(), _udp_socket(), threading.Event()

    def babble() -> None:  # the right sender, the wrong frame size
        while not stop.wait(0.01):
            robot.sendto(b"\xfe\xef" + bytes(60), ("127.0.0.1", port))

    thread = threading.Thread(target=babble, daemon=True)
    thread.start()
    try:
        code, _, err = _run(capsys, "hw", "b1", "status", "--remote", "127.0.0.1:%d" % robot.getsockname()[1],
                            "--local", str(port), "--timeout", "0.3")  # fmt: skip
    finally:
        stop.set()
        thread.join(1.0)
        robot.close()
    found = re.search(r"\((\d+) frames rejected\)", err)
    assert code == 1 and found is not None and int(found.group(1)) > 0, err
