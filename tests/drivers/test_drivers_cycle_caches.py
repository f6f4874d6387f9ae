"""The 2 ms cycle's shortcuts change nothing: a remembered decode or encode equals a fresh one,
a changed or corrupted frame is handled anew, plain-float clipping matches numpy to the bit,
and the drivers still send one frame per cycle that follows every new command."""

from __future__ import annotations

import dataclasses
import math
import struct
import threading

import numpy as np
import pytest
from drivers_lockstep import LockStep, RecordingTransport
from hypothesis import example, given, settings
from hypothesis import strategies as st

from drivers.b1 import B1Base, B1Plausible, plausible_high_state, state_from_high_state
from drivers.clock import SimClock
from drivers.codecs import B1CodecError, Z1CodecError, b1, last_frame_memo, message_builder, z1
from drivers.codecs.crc import LastCrc, unitree_crc32
from drivers.messages import FaultKind
from drivers.transport import memory_pair
from drivers.z1 import Z1Arm, clip_float
from sim.kinematic_plant import KinematicArmPlant, KinematicBasePlant
from sim.standins import B1HighLevelController, Z1Controller

finite = st.floats(-100.0, 100.0, allow_nan=False, width=32)


@st.composite
def high_cmds(draw: st.DrawFn) -> b1.HighCmd:
    return b1.HighCmd(mode=draw(st.sampled_from(list(b1.B1Mode))), velocity=(draw(finite), draw(finite)),
                      yaw_speed=draw(finite), body_height=draw(finite), encrypted_crc=draw(st.booleans()))  # fmt: skip


# ------------------------------------------------------------------ last_frame_memo


@settings(max_examples=60, deadline=None)
@given(first=high_cmds(), second=high_cmds())
def test_a_remembered_decode_equals_a_fresh_one_and_a_new_frame_is_decoded_anew(
    first: b1.HighCmd, second: b1.HighCmd
) -> None:
    decode = last_frame_memo(b1.decode_high_cmd)
    a, b = b1.encode_high_cmd(first), b1.encode_high_cmd(second)
    assert decode(a) == b1.decode_high_cmd(a) == first
    assert decode(bytes(a)) == first  # an equal frame (another object) is the same message
    assert decode(b) == b1.decode_high_cmd(b) == second
    assert decode(a) == first


def test_a_repeated_frame_gives_the_same_frozen_message() -> None:
    decode = last_frame_memo(b1.decode_high_cmd)
    frame = b1.encode_high_cmd(b1.HighCmd(mode=b1.B1Mode.WALK, velocity=(0.3, 0.0)))
    assert decode(frame) is decode(frame)


@settings(max_examples=60, deadline=None)
@given(cmd=high_cmds(), index=st.integers(0, b1.HIGH_CMD_SIZE - 1), bit=st.integers(0, 7))
@example(cmd=b1.HighCmd(), index=140, bit=0)  # the uncovered byte, every run
@example(cmd=b1.HighCmd(), index=20, bit=3)
def test_a_corrupted_copy_of_a_good_frame_is_still_rejected(cmd: b1.HighCmd, index: int, bit: int) -> None:
    decode = last_frame_memo(b1.decode_high_cmd)
    good = b1.encode_high_cmd(cmd)
    decode(good)
    bad = bytearray(good)
    bad[index] ^= 1 << bit
    if index == 140:  # the one byte the CRC does not cover (see the codec tests): it decodes,
        # to what it says (a changed `reserve`), not to the remembered good message
        assert decode(bytes(bad)) == b1.decode_high_cmd(bytes(bad)) != cmd
        return
    with pytest.raises(B1CodecError):
        decode(bytes(bad))
    assert decode(good) == cmd  # and the good frame after it is still good


def test_a_frame_that_fails_is_never_remembered() -> None:
    calls: list[bytes] = []

    def flaky(frame: bytes) -> str:
        calls.append(frame)
        if len(calls) == 1:
            raise Z1CodecError("first call fails")
        return "decoded"

    decode = last_frame_memo(flaky)
    with pytest.raises(Z1CodecError):
        decode(b"abc")
    assert decode(b"abc") == "decoded" and len(calls) == 2


def test_a_mutable_frame_is_not_remembered() -> None:
    decode = last_frame_memo(b1.decode_high_cmd)
    frame = bytearray(b1.encode_high_cmd(b1.HighCmd(mode=b1.B1Mode.WALK)))
    decode(frame)
    frame[5] ^= 0xFF  # the caller changes its buffer: the next decode must see the change
    with pytest.raises(B1CodecError, match="CRC"):
        decode(frame)


def test_extra_arguments_are_part_of_what_is_remembered() -> None:
    decode = last_frame_memo(z1.decode_send_cmd)
    frame = z1.encode_send_cmd(z1.SendCmd(state=z1.ArmFSM.SAVESTATE, payload=z1.StateName("home")))
    assert decode(frame) == z1.SendCmd(state=z1.ArmFSM.SAVESTATE, payload=z1.StateName("home"))
    as_joints = decode(frame, "joints")
    assert isinstance(as_joints.payload, z1.JointCmds) and as_joints == z1.decode_send_cmd(frame, "joints")


# ------------------------------------------------------------------ codec parts remembered by identity


@settings(max_examples=40, deadline=None)
@given(soc=st.integers(0, 100), temperature=st.integers(-128, 127), q=finite)
def test_high_state_parts_reused_by_identity_still_encode_what_changed(soc: int, temperature: int, q: float) -> None:
    motors = (b1.MotorState(temperature=30),) * 20
    first = b1.HighState(motor_state=motors, bms=b1.BmsState(soc=50))
    b1.encode_high_state(first)
    # Same motor tuple, another battery; then another motor tuple with the same battery.
    second = b1.HighState(motor_state=motors, bms=b1.BmsState(soc=soc))
    third = b1.HighState(motor_state=(b1.MotorState(q=q, temperature=temperature),) * 20, bms=second.bms)
    for state in (second, third, first):
        assert b1.decode_high_state(b1.encode_high_state(state)) == state


def test_recv_state_motor_pairs_encode_what_they_hold() -> None:
    healthy = (z1.motor_status(31, 0, 0),) * 2
    faulty = (z1.motor_status(90, 0x04, 0x80), z1.motor_status(31, 0, 0))
    for pairs in ([healthy] * 7, [faulty] + [healthy] * 6, [list(faulty)] * 7):
        state = z1.RecvState(state=2, joints=tuple(z1.JointState(pos=0.1 * i, motors=p) for i, p in enumerate(pairs)))  # type: ignore[arg-type]
        back = z1.decode_recv_state(z1.encode_recv_state(state))
        assert [j.motors for j in back.joints] == [tuple(p) for p in pairs]
    with pytest.raises(Z1CodecError, match="need 2 motor states"):
        z1.encode_recv_state(z1.RecvState(joints=(z1.JointState(motors=healthy[:1]),) * 7))  # type: ignore[arg-type]
    with pytest.raises(Z1CodecError, match="cannot encode"):
        z1.encode_recv_state(z1.RecvState(joints=(z1.JointState(motors=(z1.MotorStatus(300), z1.MotorStatus())),) * 7))


def test_message_builder_counts_arguments_both_ways() -> None:
    build = message_builder(z1.MotorStatus)
    assert build(30, 1, 64) == z1.MotorStatus(30, 1, 64)
    with pytest.raises(TypeError, match="need 3 values, got 4"):
        build(30, 1, 64, 0)
    with pytest.raises(TypeError, match="need 3 values, got 1"):
        build(30)


# ------------------------------------------------------------------ numpy's clip, one float at a time


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def numpy_clip(x: float, lo: float, hi: float, at: int = 3) -> float:
    """What the drivers computed before: `np.clip` on 7-vectors (numpy's scalar clip differs on ties)."""
    xs, los, his = np.zeros(7), np.full(7, -5.0), np.full(7, 5.0)
    xs[at], los[at], his[at] = x, lo, hi
    return float(np.clip(xs, los, his)[at])


any_float = st.floats(allow_nan=True, allow_infinity=True)


@given(x=any_float, lo=any_float, hi=any_float, at=st.integers(0, 6))
def test_clip_float_is_numpys_array_clip_to_the_bit(x: float, lo: float, hi: float, at: int) -> None:
    expected, got = numpy_clip(x, lo, hi, at), clip_float(x, lo, hi)
    assert (math.isnan(got) and math.isnan(expected)) or bits(got) == bits(expected)


@pytest.mark.parametrize("x, lo, hi", [(-0.0, 0.0, 1.0), (0.0, -0.0, 0.0), (0.0, -1.0, -0.0), (-0.0, -0.0, 0.0),
                                       (0.0, 0.0, -0.0), (0.3, 0.3, 0.3)])  # fmt: skip
def test_clip_float_ties_go_to_the_bound_as_in_numpy(x: float, lo: float, hi: float) -> None:
    assert bits(clip_float(x, lo, hi)) == bits(numpy_clip(x, lo, hi))


# ------------------------------------------------------------------ drivers: one frame per cycle, new commands go out


def b1_rig(clock: SimClock) -> LockStep:
    a, b = memory_pair()
    wire = RecordingTransport(a, clock)
    plant = KinematicBasePlant()
    return LockStep(clock, B1Base(wire, clock), B1HighLevelController(b, plant, clock), plant, wire)


def z1_rig(clock: SimClock) -> LockStep:
    a, b = memory_pair()
    wire = RecordingTransport(a, clock)
    plant = KinematicArmPlant(np.array([0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0]))
    return LockStep(clock, Z1Arm(wire, clock), Z1Controller(b, plant, clock), plant, wire)


def test_b1_repeats_a_held_command_byte_for_byte_and_sends_each_new_one() -> None:
    rig = b1_rig(SimClock())
    rig.driver.walk()
    rig.tick(5)
    assert len({f for _, f in rig.wire.sent[-4:]}) == 1  # held: identical frames
    rig.driver.set_velocity(0.3, 0.0, 0.1)
    rig.tick()
    assert b1.decode_high_cmd(rig.wire.sent[-1][1]).velocity == pytest.approx((0.3, 0.0))
    rig.driver.set_velocity(-0.2, 0.1, 0.0)
    rig.tick()
    cmd = b1.decode_high_cmd(rig.wire.sent[-1][1])
    assert cmd.velocity == pytest.approx((-0.2, 0.1)) and cmd.yaw_speed == 0.0
    assert rig.driver.stats.frames_sent == len(rig.wire.sent) == rig.ticks
    assert rig.controller.last_command == cmd and rig.controller.commands_received == rig.ticks


def test_b1_stale_velocity_still_times_out_to_zero_while_frames_repeat() -> None:
    rig = b1_rig(SimClock())
    rig.driver.set_velocity(0.5, 0.0, 0.0)
    rig.run_for(0.3)  # past the 0.2 s command timeout
    assert rig.driver.velocity_stale and rig.driver.stats.command_timeouts == 1
    assert b1.decode_high_cmd(rig.wire.sent[-1][1]).velocity == (0.0, 0.0)


def test_b1_identical_states_are_each_counted() -> None:
    rig = b1_rig(SimClock())
    rig.run_for(0.1)  # standing still: the stand-in repeats one state frame
    assert rig.driver.stats.states_received == rig.ticks - 1 and rig.driver.state_age() <= 0.002 + 1e-12


def test_z1_hold_repeats_one_frame_and_a_new_target_goes_out_rate_limited() -> None:
    rig = z1_rig(SimClock())
    rig.tick(2)
    rig.driver.joint_ctrl()
    rig.run_for(0.1)
    held = [f for _, f in rig.wire.sent[-5:]]
    assert len(set(held)) == 1 and rig.driver.fsm == z1.ArmFSM.JOINTCTRL
    q = rig.driver.state.q.copy()
    target = q + np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig.driver.set_joint_target(target)
    rig.tick()
    first = z1.decode_send_cmd(rig.wire.sent[-1][1]).payload.joints[0].pos  # type: ignore[union-attr]
    step = rig.driver.config.max_velocity[0] * rig.driver.period_s
    assert first == pytest.approx(q[0] + step, abs=1e-6)  # rate limited, not a jump
    for _ in range(60):
        rig.driver.set_joint_target(target)
        rig.tick()
    assert z1.decode_send_cmd(rig.wire.sent[-1][1]).payload.joints[0].pos == pytest.approx(target[0], abs=1e-6)  # type: ignore[union-attr]
    assert rig.driver.stats.frames_sent == len(rig.wire.sent) == rig.ticks


def test_z1_motor_fault_after_many_healthy_identical_frames_still_latches() -> None:
    rig = z1_rig(SimClock())
    rig.run_for(0.2)  # many identical healthy motor statuses first
    rig.controller.faults.motor_error[1] = 0x04
    rig.tick(rig.driver.config.fault_debounce_frames + 1)
    assert rig.driver.fault is not None and rig.driver.fault.kind == FaultKind.MOTOR_ERROR


def test_z1_one_corrupt_state_among_identical_ones_is_rejected_and_counted() -> None:
    rig = z1_rig(SimClock())
    rig.run_for(0.05)
    good = z1.encode_recv_state(rig.controller.state_message())
    bad = bytearray(good)
    struct.pack_into("<f", bad, 6 + 12, float("nan"))  # joint 1's position
    driver_end = rig.driver.transport.inner
    before = rig.driver.stats.as_dict()
    for frame in (good, bytes(bad), good):
        driver_end._deliver(frame)  # as if the controller had sent it
    rig.driver.step()
    after = rig.driver.stats.as_dict()
    assert after["frames_rejected"] - before["frames_rejected"] == 1
    assert after["states_received"] - before["states_received"] >= 2


# ------------------------------------------------------------------ transport wake-ups


def test_memory_receive_waiting_on_a_thread_is_woken_by_a_send() -> None:
    a, b = memory_pair()
    got: list[bytes | None] = []
    waiting = threading.Event()

    def receiver() -> None:
        waiting.set()
        got.append(b.receive(timeout_s=10.0))

    thread = threading.Thread(target=receiver)
    thread.start()
    waiting.wait()
    a.send(b"hello")
    thread.join(timeout=10.0)
    assert got == [b"hello"]


def test_memory_close_wakes_a_waiting_receiver() -> None:
    _, b = memory_pair()
    got: list[bytes | None] = []
    thread = threading.Thread(target=lambda: got.append(b.receive(timeout_s=10.0)))
    thread.start()
    while not b._waiting and thread.is_alive():  # noqa: SLF001 - wait until it really waits
        threading.Event().wait(0.001)
    b.close()
    thread.join(timeout=10.0)
    assert got == [None] and not thread.is_alive()


# ------------------------------------------------------------------ remembered CRC


@settings(max_examples=80, deadline=None)
@given(first=st.binary(max_size=1200), second=st.binary(max_size=1200))
def test_a_remembered_crc_equals_a_fresh_one_for_any_bytes(first: bytes, second: bytes) -> None:
    crc = LastCrc()
    for data in (first, first, second, first, bytes(bytearray(second))):
        assert crc(data) == unitree_crc32(data)
    assert crc(bytearray(first)) == unitree_crc32(first)  # a bytearray is answered, not remembered


def test_a_high_state_checked_after_its_encode_still_rejects_a_flipped_bit() -> None:
    frame = b1.encode_high_state(b1.HighState(body_height=0.58, reserve=7))
    assert b1.decode_high_state(frame).reserve == 7  # its CRC was remembered by the encode
    bad = bytearray(frame)
    bad[600] ^= 0x10
    with pytest.raises(B1CodecError):
        b1.decode_high_state(bytes(bad))
    assert b1.decode_high_state(frame).body_height == pytest.approx(0.58)


# ------------------------------------------------------------------ plausibility, per cycle

_bounds = B1Plausible()
wide = st.floats(-400.0, 400.0, allow_nan=False, width=32)
oddities = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 5.0, -5.0001, 3.2, -3.2001, 1.5, 1.5001])
value = st.one_of(wide, oddities)


def _spec_problem(msg: b1.HighState) -> str | None:
    """The plausibility rule as specified: first the mode, then finiteness of every float,
    then each bound in this order."""
    imu = msg.imu
    floats = (*msg.position, *msg.velocity, msg.yaw_speed, msg.body_height, msg.progress, msg.foot_raise_height,
              *imu.rpy, *imu.quaternion, *imu.gyroscope, *imu.accelerometer)  # fmt: skip
    if msg.mode not in {int(m) for m in b1.B1Mode}:
        return f"unknown mode {msg.mode}"
    if not all(math.isfinite(v) for v in floats):
        return "non-finite value"
    peak = lambda vs: max(abs(v) for v in vs)  # noqa: E731
    for name, ok in (
        ("position", peak(msg.position) <= _bounds.position),
        ("velocity", peak(msg.velocity) <= _bounds.velocity),
        ("yaw_speed", abs(msg.yaw_speed) <= _bounds.yaw_speed),
        ("body_height", _bounds.body_height[0] <= msg.body_height <= _bounds.body_height[1]),
        ("foot_raise_height", abs(msg.foot_raise_height) <= _bounds.foot_raise_height),
        ("rpy", peak(imu.rpy) <= _bounds.angle),
        ("quaternion", peak(imu.quaternion) <= _bounds.quaternion),
        ("gyroscope", peak(imu.gyroscope) <= _bounds.gyroscope),
        ("accelerometer", peak(imu.accelerometer) <= _bounds.accelerometer),
        ("soc", 0 <= msg.bms.soc <= 100),
    ):
        if not ok:
            return f"{name} out of range"
    return None


@st.composite
def high_states(draw: st.DrawFn) -> b1.HighState:
    three = st.tuples(value, value, value)
    imu = b1.ImuState(quaternion=draw(st.tuples(value, value, value, value)), gyroscope=draw(three),
                      accelerometer=draw(three), rpy=draw(three))  # fmt: skip
    return b1.HighState(imu=imu, bms=b1.BmsState(soc=draw(st.sampled_from([0, 80, 100, 101, 250]))),
                        mode=draw(st.sampled_from([0, 2, 3, 9, 11])), position=draw(three), velocity=draw(three),
                        yaw_speed=draw(value), body_height=draw(st.one_of(value, st.just(0.58))),
                        foot_raise_height=draw(value), progress=draw(value))  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(msg=high_states())
@example(msg=b1.HighState(body_height=0.58, bms=b1.BmsState(soc=80)))  # a plausible one, every run
def test_plausibility_names_the_first_broken_rule_as_specified(msg: b1.HighState) -> None:
    assert plausible_high_state(msg, _bounds) == _spec_problem(msg)


# ------------------------------------------------------------------ Z1 state frames from values

seven = st.lists(st.floats(-50.0, 50.0, allow_nan=False, width=32), min_size=7, max_size=7)
statuses = st.builds(z1.MotorStatus, st.integers(-128, 127), st.integers(0, 255), st.integers(0, 255))


@st.composite
def recv_states(draw: st.DrawFn) -> z1.RecvState:
    t, w, acc, pos = draw(seven), draw(seven), draw(seven), draw(seven)
    pairs = [(draw(statuses), draw(statuses)) for _ in range(7)]
    joints = tuple(z1.JointState(t[i], w[i], acc[i], pos[i], pairs[i]) for i in range(7))
    cart = tuple(draw(st.lists(st.floats(-4.0, 4.0, allow_nan=False), min_size=6, max_size=6)))
    return z1.RecvState(draw(st.sampled_from(list(z1.ArmFSM))), joints, cart)


@settings(max_examples=80, deadline=None)
@given(msg=recv_states())
def test_a_recv_state_packed_from_its_values_is_the_encoded_message_and_unpacks_to_them(msg: z1.RecvState) -> None:
    j = msg.joints
    frame = z1.encode_recv_fields(msg.state, [x.t for x in j], [x.w for x in j], [x.acc for x in j],
                                  [x.pos for x in j], [x.motors for x in j], msg.cartesian)  # fmt: skip
    assert frame == z1.encode_recv_state(msg)
    v = z1.unpack_recv_state(frame)
    back = z1.decode_recv_state(frame)
    assert v[z1.RECV_STATE] == back.state == msg.state
    assert v[z1.RECV_POS] == tuple(x.pos for x in back.joints)
    assert v[z1.RECV_T] == tuple(x.t for x in back.joints) and v[z1.RECV_W] == tuple(x.w for x in back.joints)
    assert v[z1.RECV_ACC] == tuple(x.acc for x in back.joints) and v[z1.RECV_CARTESIAN] == back.cartesian
    assert tuple(map(z1.motor_pair, v[z1.RECV_MOTORS])) == tuple(x.motors for x in back.joints)


def test_recv_fields_refuse_a_joint_too_few() -> None:
    with pytest.raises(Z1CodecError):
        z1.encode_recv_fields(2, [0.0] * 6, [0.0] * 7, [0.0] * 7, [0.0] * 7, [(z1.MotorStatus(),) * 2] * 7, (0.0,) * 6)


def test_the_z1_stand_in_sends_its_state_message_and_the_driver_keeps_it_raw() -> None:
    rig = z1_rig(SimClock())
    rig.driver.joint_ctrl()
    rig.run_for(0.1)
    rig.controller.faults.temperature[2] = 55  # a non-nominal motor pair too
    rig.tick()
    controller_end = rig.controller.transport
    sent: list[bytes] = []
    real_send = controller_end.send
    controller_end.send = lambda frame: (sent.append(frame), real_send(frame))  # type: ignore[method-assign]
    rig.tick()
    assert sent[-1] == z1.encode_recv_state(rig.controller.state_message())  # nothing moved since
    assert rig.driver.raw_state == z1.decode_recv_state(sent[-1])
    assert rig.driver.state is not None and rig.driver.state.temperatures[2, 0] == 55


@settings(max_examples=150, deadline=None)
@given(msg=high_states(), counter=st.integers(0, 2**32 - 1))
@example(msg=b1.HighState(body_height=0.58, bms=b1.BmsState(soc=80)), counter=1)
def test_the_b1_driver_reads_a_state_frame_as_its_decoded_message_says(msg: b1.HighState, counter: int) -> None:
    """The driver reads the frame's values without decoding the message: what it keeps, and
    why it refuses a frame, are what the decoded message gives."""
    frame = b1.encode_high_state(dataclasses.replace(msg, reserve=counter))
    decoded = b1.decode_high_state(frame)
    driver_end, robot_end = memory_pair()
    clock = SimClock()
    base = B1Base(driver_end, clock)
    clock.advance(0.002)
    robot_end.send(frame)
    base.step()
    problem = plausible_high_state(decoded, base.config.plausible)
    if problem is None:
        assert base.state == state_from_high_state(decoded, clock.now())
        assert base.raw_state == decoded and base.stats.frames_rejected == 0
    else:
        assert base.state is None and base.raw_state is None and base.last_rejection == problem


@settings(max_examples=80, deadline=None)
@given(msg=high_states(), encrypted=st.booleans())
def test_a_high_state_packed_from_its_unpacked_values_is_the_same_frame(msg: b1.HighState, encrypted: bool) -> None:
    frame = b1.encode_high_state(dataclasses.replace(msg, encrypted_crc=encrypted))
    head, tail, soc = b1.unpack_high_state(frame)
    assert soc == msg.bms.soc
    assert b1.pack_high_state(head, msg.motor_state, msg.bms, tail, encrypted) == frame


def test_pack_high_state_refuses_a_short_remote_and_a_missing_value() -> None:
    head, tail, _ = b1.unpack_high_state(b1.encode_high_state(b1.HighState()))
    short = list(tail)
    short[b1.TAIL_WIRELESS_REMOTE] = bytes(39)
    with pytest.raises(B1CodecError):
        b1.pack_high_state(head, b1.HighState().motor_state, b1.BmsState(), short, False)
    with pytest.raises(B1CodecError):
        b1.pack_high_state(head, b1.HighState().motor_state, b1.BmsState(), tail[:-1], False)


@pytest.mark.parametrize("mode", ["walk", "stand_down", "force_stand"])
def test_the_b1_stand_in_sends_its_state_message(mode: str) -> None:
    rig = b1_rig(SimClock())
    if mode == "walk":
        rig.driver.set_velocity(0.4, 0.1, 0.3)
    elif mode == "stand_down":
        rig.driver.stand_down()
    else:
        rig.driver.set_body_pose(0.05, 0.1, 0.0, 0.2)
    rig.run_for(0.3)
    controller_end = rig.controller.transport
    sent: list[bytes] = []
    real_send = controller_end.send
    controller_end.send = lambda frame: (sent.append(frame), real_send(frame))  # type: ignore[method-assign]
    rig.controller.step()  # the plant does not move between this frame and the message below
    assert sent[-1] == b1.encode_high_state(rig.controller.state_message())
