"""Wire codecs: byte-exact against the vendor-checked vectors, round trips, and only the codec's
own error type on bad bytes."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.codecs import B1CodecError, CodecError, MotorCodecError, Z1CodecError, b1, gom8010, mit, z1
from drivers.codecs.crc import crc16_kermit, unitree_crc32, unitree_crc32_encrypted

VECTORS = json.loads((Path(__file__).resolve().parents[1] / "data" / "unitree_vectors.json").read_text())

f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
f64 = st.floats(allow_nan=False, allow_infinity=False)
u8, i8 = st.integers(0, 255), st.integers(-128, 127)
u16, i16 = st.integers(0, 0xFFFF), st.integers(-32768, 32767)
u32, i32 = st.integers(0, 2**32 - 1), st.integers(-(2**31), 2**31 - 1)


def tup(strategy: st.SearchStrategy, n: int) -> st.SearchStrategy:
    return st.tuples(*([strategy] * n))


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


# ---------------------------------------------------------------- checksums


def test_crc16_kermit_check_value() -> None:
    assert crc16_kermit(b"123456789") == 0x2189


def test_encrypted_crc_is_the_documented_rotation() -> None:
    c = 0x12345678
    x = c ^ 0xEDCAB9DE
    assert unitree_crc32_encrypted(c) == ((x >> 8) | (x << 24)) & 0xFFFFFFFF


# ---------------------------------------------------------------- B1 vectors


@pytest.mark.parametrize("vec", VECTORS["b1_high_cmd"], ids=lambda v: v["name"])
def test_b1_high_cmd_vectors_are_byte_exact(vec: dict) -> None:
    frame = bytes.fromhex(vec["hex"])
    fields = vec["fields"]
    cmd = b1.HighCmd(
        mode=fields.get("mode", 0),
        gait_type=fields.get("gait", 0),
        velocity=tuple(fields.get("velocity", (0.0, 0.0))),
        yaw_speed=fields.get("yaw_speed", 0.0),
        euler=tuple(fields.get("euler", (0.0, 0.0, 0.0))),
        body_height=fields.get("body_height", 0.0),
    )
    assert b1.encode_high_cmd(cmd) == frame
    decoded = b1.decode_high_cmd(frame)
    assert decoded.mode == cmd.mode and decoded.gait_type == cmd.gait_type
    assert all(close(a, b) for a, b in zip(decoded.velocity + decoded.euler, cmd.velocity + cmd.euler))


@pytest.mark.parametrize("vec", VECTORS["b1_high_state"], ids=lambda v: v["name"])
def test_b1_high_state_vectors_decode_and_reencode_byte_exact(vec: dict) -> None:
    frame = bytes.fromhex(vec["hex"])
    fields = vec["fields"]
    state = b1.decode_high_state(frame)
    assert state.mode == fields["mode"]
    assert state.gait_type == fields["gait"]
    assert all(close(a, b) for a, b in zip(state.position, fields["position"]))
    assert all(close(a, b) for a, b in zip(state.imu.rpy, fields["rpy"]))
    if "velocity" in fields:
        assert all(close(a, b) for a, b in zip(state.velocity, fields["velocity"]))
        assert close(state.yaw_speed, fields["yaw_speed"])
    if "soc" in fields:
        assert state.bms.soc == fields["soc"]
    assert state.encrypted_crc == fields.get("encrypted", False)
    assert b1.encode_high_state(state) == frame


def test_b1_crc_mismatch_is_rejected() -> None:
    frame = bytearray(bytes.fromhex(VECTORS["b1_high_cmd"][1]["hex"]))
    frame[60] ^= 0x01
    with pytest.raises(B1CodecError, match="CRC mismatch"):
        b1.decode_high_cmd(bytes(frame))


def test_b1_byte_140_is_outside_the_crc() -> None:
    frame = bytearray(bytes.fromhex(VECTORS["b1_high_cmd"][0]["hex"]))
    frame[140] = 0x55
    assert b1.decode_high_cmd(bytes(frame)).reserve == 0x55 << 24


def test_b1_battery_off_byte_is_never_encoded() -> None:
    with pytest.raises(B1CodecError, match="battery off"):
        b1.encode_high_cmd(b1.HighCmd(bms_off=0xA5))


def test_b1_non_finite_command_is_refused() -> None:
    with pytest.raises(B1CodecError, match="finite"):
        b1.encode_high_cmd(b1.HighCmd(velocity=(math.nan, 0.0)))


def test_b1_low_level_frame_is_rejected_with_reason() -> None:
    frame = bytearray(bytes.fromhex(VECTORS["b1_high_cmd"][0]["hex"]))
    frame[2] = 0xFF
    with pytest.raises(B1CodecError, match="levelFlag"):
        b1.decode_high_cmd(bytes(frame))


high_cmds = st.builds(
    b1.HighCmd,
    mode=u8, gait_type=u8, speed_level=u8, foot_raise_height=f32, body_height=f32, position=tup(f32, 2),
    euler=tup(f32, 3), velocity=tup(f32, 2), yaw_speed=f32, d_com_xy=tup(f32, 2), d_stand_foot_xy=tup(f32, 2),
    bms_off=u8.filter(lambda b: b != 0xA5), bms_reserve=st.binary(min_size=3, max_size=3),
    led=st.binary(min_size=12, max_size=12), wireless_remote=st.binary(min_size=40, max_size=40), reserve=u32,
    frame_reserve=u8, sn=tup(u32, 2), version=tup(u32, 2), band_width=u16, encrypted_crc=st.booleans(),
)  # fmt: skip

motor_states = st.builds(
    b1.MotorState, mode=u8, q=f32, dq=f32, ddq=f32, tau_est=f32, q_raw=f32, dq_raw=f32, ddq_raw=f32,
    temperature=i8, reserve=tup(u32, 2),
)  # fmt: skip
high_states = st.builds(
    b1.HighState,
    imu=st.builds(b1.ImuState, quaternion=tup(f32, 4), gyroscope=tup(f32, 3), accelerometer=tup(f32, 3),
                  rpy=tup(f32, 3), temperature=i8),
    motor_state=tup(motor_states, 20),
    bms=st.builds(b1.BmsState, version_h=u8, version_l=u8, bms_status=u8, soc=u8, current=i32, cycle=u16,
                  bq_ntc=tup(i8, 8), mcu_ntc=tup(i8, 8), cell_vol=tup(u16, 30)),
    foot_force=tup(i16, 4), foot_force_est=tup(i16, 4), mode=u8, progress=f32, gait_type=u8,
    foot_raise_height=f32, position=tup(f32, 3), body_height=f32, velocity=tup(f32, 3), yaw_speed=f32,
    range_obstacle=tup(f32, 4), foot_position_2_body=tup(f32, 12), foot_speed_2_body=tup(f32, 12),
    wireless_remote=st.binary(min_size=40, max_size=40), reserve=u32, encrypted_crc=st.booleans(),
)  # fmt: skip


@given(high_cmds)
def test_b1_high_cmd_round_trips(cmd: b1.HighCmd) -> None:
    frame = b1.encode_high_cmd(cmd)
    assert len(frame) == b1.HIGH_CMD_SIZE
    back = b1.decode_high_cmd(frame)
    assert back == cmd and back.encrypted_crc == cmd.encrypted_crc


@settings(
    max_examples=25,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(high_states)
def test_b1_high_state_round_trips(state: b1.HighState) -> None:
    frame = b1.encode_high_state(state)
    assert len(frame) == b1.HIGH_STATE_SIZE
    assert b1.decode_high_state(frame) == state


# ---------------------------------------------------------------- Z1


@pytest.mark.parametrize("vec", VECTORS["z1_send_cmd"], ids=lambda v: v["name"])
def test_z1_send_cmd_vectors_are_byte_exact(vec: dict) -> None:
    frame = bytes.fromhex(vec["hex"])
    if vec["state"] == z1.ArmFSM.JOINTCTRL:
        payload: z1.Payload = z1.JointCmds(tuple(z1.JointCmd(pos=q) for q in vec["q"]))
        cmd = z1.SendCmd(state=z1.ArmFSM.JOINTCTRL, track=1, payload=payload)
    else:
        payload = z1.TrajCmd(traj_type=z1.TrajType.MOVEJ, posture0=tuple(vec["posture0"]),
                             gripper_pos=vec["gripper"], max_speed=vec["max_speed"])  # fmt: skip
        cmd = z1.SendCmd(state=vec["state"], track=0, payload=payload)
    assert z1.encode_send_cmd(cmd) == frame
    assert z1.encode_send_cmd(z1.decode_send_cmd(frame)) == frame


@pytest.mark.parametrize("vec", VECTORS["z1_recv_state"], ids=lambda v: v["name"])
def test_z1_recv_state_vectors_decode_and_reencode(vec: dict) -> None:
    frame = bytes.fromhex(vec["hex"])
    state = z1.decode_recv_state(frame)
    assert state.state == vec["state"]
    assert all(close(j.pos, q) for j, q in zip(state.joints, vec["q"]))
    assert [j.motors[0].temperature for j in state.joints] == vec["temps"]
    assert all(m.error == 0 and m.connection == z1.Connection.OK for j in state.joints for m in j.motors)
    assert z1.encode_recv_state(state) == frame


def test_z1_connection_is_bits_6_and_7() -> None:
    assert z1.MotorStatus(connection_bits=0x40).connection == z1.Connection.DISCONNECTED
    assert z1.MotorStatus(connection_bits=0x80 | 0x01).connection == z1.Connection.CRC_ERROR


joint_cmds = st.builds(z1.JointCmds, joints=tup(st.builds(z1.JointCmd, t=f32, w=f32, pos=f32, kp=f32, kw=f32), 7))
traj_cmds = st.builds(z1.TrajCmd, traj_type=i32, posture0=tup(f64, 6), posture1=tup(f64, 6), gripper_pos=f64,
                      max_speed=f64, stop_time=f64, traj_order=i32)  # fmt: skip
names = st.builds(z1.StateName, name=st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=10))
joint_states = st.sampled_from([s for s in z1.ArmFSM if z1.union_form_for(s) == "joints"])
traj_states = st.sampled_from([s for s in z1.ArmFSM if z1.union_form_for(s) == "traj"])
name_states = st.sampled_from([s for s in z1.ArmFSM if z1.union_form_for(s) == "name"])
send_cmds = st.one_of(
    st.builds(z1.SendCmd, state=joint_states, track=u8, payload=joint_cmds),
    st.builds(z1.SendCmd, state=traj_states, track=u8, payload=traj_cmds),
    st.builds(z1.SendCmd, state=name_states, track=u8, payload=names),
)
motor_status = st.builds(z1.MotorStatus, temperature=i8, error=u8, connection_bits=u8)
recv_states = st.builds(
    z1.RecvState, state=i32,
    joints=tup(st.builds(z1.JointState, t=f32, w=f32, acc=f32, pos=f32, motors=tup(motor_status, 2)), 7),
    cartesian=tup(f64, 6),
)  # fmt: skip


@given(send_cmds)
def test_z1_send_cmd_round_trips_in_all_three_union_forms(cmd: z1.SendCmd) -> None:
    frame = z1.encode_send_cmd(cmd)
    assert len(frame) == z1.SEND_CMD_SIZE
    assert z1.decode_send_cmd(frame) == cmd


@given(recv_states)
def test_z1_recv_state_round_trips(state: z1.RecvState) -> None:
    frame = z1.encode_recv_state(state)
    assert len(frame) == z1.RECV_STATE_SIZE
    assert z1.decode_recv_state(frame) == state


# ---------------------------------------------------------------- GO-M8010-6


def test_gom8010_vector_is_byte_exact() -> None:
    (vec,) = VECTORS["gom8010_cmd"]
    cmd = gom8010.GoCommand(vec["id"], vec["status"], vec["tau"], vec["dq"], vec["q"], vec["kp"], vec["kd"])
    assert gom8010.encode_command(cmd) == bytes.fromhex(vec["hex"])
    back = gom8010.decode_command(bytes.fromhex(vec["hex"]))
    assert back.motor_id == 1 and back.status == gom8010.MotorStatusMode.FOC
    assert abs(back.q - vec["q"]) < 2 * math.pi / 32768 and abs(back.dq - vec["dq"]) < 2 * math.pi / 256


@given(st.builds(gom8010.GoCommand, motor_id=st.integers(0, 15), status=st.integers(0, 7),
                 tau=st.floats(-127.99, 127.99), dq=st.floats(-804, 804), q=st.floats(-1000, 1000),
                 kp=st.floats(0, 25.599), kd=st.floats(0, 25.599)))  # fmt: skip
def test_gom8010_command_round_trips_within_resolution(cmd: gom8010.GoCommand) -> None:
    back = gom8010.decode_command(gom8010.encode_command(cmd))
    assert (back.motor_id, back.status) == (cmd.motor_id, cmd.status)
    assert abs(back.tau - cmd.tau) <= 0.5 / 256 + 1e-12
    assert abs(back.dq - cmd.dq) <= math.pi / 256 + 1e-9
    assert abs(back.q - cmd.q) <= math.pi / 32768 + 1e-9
    assert abs(back.kp - cmd.kp) <= 12.8 / 32768 + 1e-12 and abs(back.kd - cmd.kd) <= 12.8 / 32768 + 1e-12


@given(st.builds(gom8010.GoReply, motor_id=st.integers(0, 15), status=st.integers(0, 7),
                 tau=st.floats(-127, 127), dq=st.floats(-800, 800), q=st.floats(-1000, 1000),
                 temperature=i8, error=st.integers(0, 7), force=st.integers(0, 4095)))  # fmt: skip
def test_gom8010_reply_round_trips(reply: gom8010.GoReply) -> None:
    back = gom8010.decode_reply(gom8010.encode_reply(reply))
    assert (back.motor_id, back.status, back.temperature, back.error, back.force) == (
        reply.motor_id, reply.status, reply.temperature, reply.error, reply.force)  # fmt: skip
    assert abs(back.q - reply.q) <= math.pi / 32768 + 1e-9


def test_gom8010_out_of_range_values_are_clamped_not_wrapped() -> None:
    back = gom8010.decode_command(gom8010.encode_command(gom8010.GoCommand(tau=1000.0, kp=99.0)))
    assert back.tau == pytest.approx(127.99, abs=1 / 256) and back.kp == pytest.approx(25.599, abs=1e-3)


# ---------------------------------------------------------------- MIT


def test_mit_special_frames() -> None:
    assert mit.ENTER_MOTOR_MODE.hex() == "fffffffffffffffc"
    assert mit.EXIT_MOTOR_MODE.hex() == "fffffffffffffffd"
    assert mit.SET_ZERO.hex() == "fffffffffffffffe"


mit_ranges = st.builds(mit.MitRanges, p_max=st.floats(0.5, 100), v_max=st.floats(0.5, 100), t_max=st.floats(0.5, 100),
                       kp_max=st.floats(1, 1000), kd_max=st.floats(0.1, 50))  # fmt: skip


@given(mit_ranges, st.data())
def test_mit_command_round_trips_within_one_code(ranges: mit.MitRanges, data: st.DataObject) -> None:
    cmd = mit.MitCommand(
        data.draw(st.floats(-ranges.p_max, ranges.p_max)), data.draw(st.floats(-ranges.v_max, ranges.v_max)),
        data.draw(st.floats(0, ranges.kp_max)), data.draw(st.floats(0, ranges.kd_max)),
        data.draw(st.floats(-ranges.t_max, ranges.t_max)),
    )  # fmt: skip
    back = mit.decode_command(mit.encode_command(cmd, ranges), ranges)
    step = mit.resolution(ranges)
    for name in ("position", "velocity", "kp", "kd", "torque"):
        assert abs(getattr(back, name) - getattr(cmd, name)) <= getattr(step, name) * 1.0001 + 1e-9, name


@given(st.integers(0, 255), st.floats(-12.5, 12.5), st.floats(-50, 50), st.floats(-18, 18))
def test_mit_reply_round_trips(motor_id: int, p: float, v: float, t: float) -> None:
    back = mit.decode_reply(mit.encode_reply(mit.MitReply(motor_id, p, v, t)))
    step = mit.resolution()
    assert back.motor_id == motor_id
    assert abs(back.position - p) <= step.position + 1e-9 and abs(back.torque - t) <= step.torque + 1e-9


# ---------------------------------------------------------------- bad bytes only raise the codec's error

DECODERS = [
    (b1.decode_high_cmd, B1CodecError, b1.HIGH_CMD_SIZE),
    (b1.decode_high_state, B1CodecError, b1.HIGH_STATE_SIZE),
    (z1.decode_send_cmd, Z1CodecError, z1.SEND_CMD_SIZE),
    (z1.decode_recv_state, Z1CodecError, z1.RECV_STATE_SIZE),
    (gom8010.decode_command, MotorCodecError, gom8010.CMD_SIZE),
    (gom8010.decode_reply, MotorCodecError, gom8010.REPLY_SIZE),
    (mit.decode_command, MotorCodecError, mit.COMMAND_SIZE),
    (mit.decode_reply, MotorCodecError, mit.REPLY_SIZE),
]


@pytest.mark.parametrize("decode,error,size", DECODERS, ids=lambda x: getattr(x, "__qualname__", str(x)))
@settings(max_examples=60)
@given(data=st.data())
def test_random_bytes_raise_only_the_codec_error(decode, error, size, data: st.DataObject) -> None:  # type: ignore[no-untyped-def]
    raw = data.draw(st.one_of(st.binary(max_size=2 * size), st.binary(min_size=size, max_size=size)))
    try:
        decode(raw)
    except error:
        pass


VALID_FRAMES = [
    (b1.decode_high_cmd, B1CodecError, bytes.fromhex(VECTORS["b1_high_cmd"][1]["hex"])),
    (b1.decode_high_state, B1CodecError, bytes.fromhex(VECTORS["b1_high_state"][0]["hex"])),
    (gom8010.decode_command, MotorCodecError, bytes.fromhex(VECTORS["gom8010_cmd"][0]["hex"])),
    (z1.decode_send_cmd, Z1CodecError, bytes.fromhex(VECTORS["z1_send_cmd"][0]["hex"])),
    (z1.decode_recv_state, Z1CodecError, bytes.fromhex(VECTORS["z1_recv_state"][0]["hex"])),
]


@pytest.mark.parametrize("decode,error,frame", VALID_FRAMES, ids=lambda x: getattr(x, "__qualname__", "frame"))
@settings(max_examples=60)
@given(data=st.data())
def test_corrupted_frames_raise_only_the_codec_error(decode, error, frame: bytes, data: st.DataObject) -> None:  # type: ignore[no-untyped-def]
    buf = bytearray(frame)
    index = data.draw(st.integers(0, len(buf) - 1))
    buf[index] ^= data.draw(st.integers(1, 255))
    cut = data.draw(st.sampled_from([None, 0, 1, len(buf) - 1]))
    raw = bytes(buf if cut is None else buf[:cut])
    try:
        decode(raw)
    except error:
        return
    # Only frames without a checksum (Z1) may decode after corruption, and never when truncated;
    # a B1 frame may only if the flipped byte is one the CRC does not cover.
    assert cut is None
    uncovered = {b1.decode_high_cmd: {140}, b1.decode_high_state: {1132, 1133, 1134}}
    assert decode in (z1.decode_send_cmd, z1.decode_recv_state) or index in uncovered.get(decode, set())


@pytest.mark.parametrize("decode,error,frame", VALID_FRAMES[:3], ids=lambda x: getattr(x, "__qualname__", "frame"))
def test_every_single_bit_flip_in_a_crc_frame_is_rejected(decode, error, frame: bytes) -> None:  # type: ignore[no-untyped-def]
    for index in range(len(frame)):
        if decode is b1.decode_high_cmd and index == 140:
            continue  # byte 140 is not covered by the B1 CRC (documented)
        if decode is b1.decode_high_state and 1132 <= index < 1135:
            continue  # bytes between the covered words and the CRC
        buf = bytearray(frame)
        buf[index] ^= 0x10
        with pytest.raises(error):
            decode(bytes(buf))


def test_all_codec_errors_share_one_base() -> None:
    assert all(issubclass(e, CodecError) for e in (B1CodecError, Z1CodecError, MotorCodecError))
    assert issubclass(CodecError, ValueError)


def test_unitree_crc32_covers_the_word_stream() -> None:
    frame = bytes.fromhex(VECTORS["b1_high_cmd"][0]["hex"])
    assert unitree_crc32(frame[:140]) == struct.unpack_from("<I", frame, 141)[0]


@given(st.binary(max_size=1200).map(lambda b: b[: len(b) // 4 * 4]))
def test_fast_unitree_crc32_equals_the_reference_definition(data: bytes) -> None:
    from drivers.codecs.crc import unitree_crc32_reference

    assert unitree_crc32(data) == unitree_crc32_reference(data)
