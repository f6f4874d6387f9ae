"""Unitree Z1 V2 SDK wire format between the user program and ``z1_controller``.

Little-endian, packed, head ``FE FF``, no checksum; enums are i32.
SendCmd (147 B): head, state i32, track u8, then a 140-byte union holding one of
:class:`JointCmds` (7 x JointCmd; index 6 is the gripper), :class:`TrajCmd`, or
:class:`StateName` (a label for SAVESTATE/TOSTATE). Which one a frame carries is not on the
wire; :func:`union_form_for` derives it from the FSM state, as the controller does.
RecvState (208 B): head, state i32, 7 x JointState (with two motor states each), cartesian
state (roll, pitch, yaw, x, y, z).
"""

from __future__ import annotations

import enum
import functools
import struct
from dataclasses import dataclass
from typing import Any, Literal, Sequence, Union

from drivers.codecs import Z1CodecError, all_finite, message_builder

HEAD = b"\xfe\xff"
SEND_CMD_SIZE = 147
RECV_STATE_SIZE = 208
UNION_SIZE = 140
NAME_SIZE = 10

_SEND_HDR = struct.Struct("<2siB")
_JOINT_CMDS = struct.Struct("<" + "5f" * 7)
_TRAJ = struct.Struct("<i6d6ddddi")
_RECV = struct.Struct("<2si" + "4fbBBbBB" * 7 + "6d")
assert _SEND_HDR.size + UNION_SIZE == SEND_CMD_SIZE and _RECV.size == RECV_STATE_SIZE
assert _JOINT_CMDS.size == UNION_SIZE and _TRAJ.size <= UNION_SIZE
# RecvState with each joint's two motor states as one 6-byte field (`motor_pair`, `_motor_pair_bytes`).
_RECV_KEYED = struct.Struct("<2si" + "4f6s" * 7 + "6d")
_MOTOR_PAIR = struct.Struct("<bBBbBB")
assert _RECV_KEYED.size == RECV_STATE_SIZE


class ArmFSM(enum.IntEnum):
    """Z1 controller states (ArmFSMState)."""

    INVALID = 0
    PASSIVE = 1
    JOINTCTRL = 2
    CARTESIAN = 3
    MOVEJ = 4
    MOVEL = 5
    MOVEC = 6
    TRAJECTORY = 7
    TOSTATE = 8
    SAVESTATE = 9
    TEACH = 10
    TEACHREPEAT = 11
    CALIBRATION = 12
    SETTRAJ = 13
    BACKTOSTART = 14
    NEXT = 15
    LOWCMD = 16


class TrajType(enum.IntEnum):
    MOVEJ = 0
    MOVEL = 1
    MOVEC = 2
    STOP = 3


class MotorError(enum.IntFlag):
    """Motor_State.error bits."""

    PHASE_OVERCURRENT = 0x01
    LEAKAGE = 0x02
    OVERHEAT = 0x04
    POSITION_JUMP = 0x20


class Connection(enum.IntEnum):
    """Motor_State.connection bits 6-7."""

    OK = 0
    DISCONNECTED = 1
    CRC_ERROR = 2


@dataclass(frozen=True)
class JointCmd:
    """One joint's command: feed-forward torque t (N m), velocity w (rad/s), position pos (rad),
    gains kp, kw (controller units)."""

    t: float = 0.0
    w: float = 0.0
    pos: float = 0.0
    kp: float = 0.0
    kw: float = 0.0


@dataclass(frozen=True)
class JointCmds:
    """Union form 1: seven JointCmd, joints 1..6 then the gripper."""

    joints: tuple[JointCmd, ...] = (JointCmd(),) * 7


@dataclass(frozen=True)
class TrajCmd:
    """Union form 2. posture0/posture1: (roll, pitch, yaw, x, y, z) rad, m (posture1 only for MoveC;
    in CARTESIAN posture0 carries a twist (wx, wy, wz, vx, vy, vz)). gripper_pos rad; max_speed
    rad/s (MoveJ) or m/s; stop_time s."""

    traj_type: int = TrajType.MOVEJ
    posture0: tuple[float, ...] = (0.0,) * 6
    posture1: tuple[float, ...] = (0.0,) * 6
    gripper_pos: float = 0.0
    max_speed: float = 0.0
    stop_time: float = 0.0
    traj_order: int = 0


@dataclass(frozen=True)
class StateName:
    """Union form 3: an ASCII label of at most 10 bytes (SAVESTATE / TOSTATE)."""

    name: str = ""


Payload = Union[JointCmds, TrajCmd, StateName]
UnionForm = Literal["joints", "traj", "name"]

_TRAJ_STATES = frozenset({ArmFSM.CARTESIAN, ArmFSM.MOVEJ, ArmFSM.MOVEL, ArmFSM.MOVEC})
_NAME_STATES = frozenset({ArmFSM.TOSTATE, ArmFSM.SAVESTATE})


def union_form_for(state: int) -> UnionForm:
    """Which union member the controller reads for FSM `state`."""
    if state in _TRAJ_STATES:
        return "traj"
    if state in _NAME_STATES:
        return "name"
    return "joints"


@dataclass(frozen=True)
class SendCmd:
    """User program -> controller. `track` = 1 streams targets (JOINTCTRL/CARTESIAN)."""

    state: int = ArmFSM.PASSIVE
    track: int = 0
    payload: Payload = JointCmds()


@dataclass(frozen=True)
class MotorStatus:
    """Motor_State: temperature degC, error bits (MotorError), connection (Connection)."""

    temperature: int = 0
    error: int = 0
    connection_bits: int = 0

    @property
    def connection(self) -> int:
        """Bits 6-7 of the connection byte: 0 ok, 1 disconnected, 2 CRC error."""
        return (self.connection_bits >> 6) & 0x3


@dataclass(frozen=True)
class JointState:
    """One joint: torque t (N m), velocity w (rad/s), acc (rad/s^2), pos (rad), two motor states."""

    t: float = 0.0
    w: float = 0.0
    acc: float = 0.0
    pos: float = 0.0
    motors: tuple[MotorStatus, MotorStatus] = (MotorStatus(), MotorStatus())


@dataclass(frozen=True)
class RecvState:
    """Controller -> user program. cartesian: (roll, pitch, yaw, x, y, z) of the end effector."""

    state: int = ArmFSM.INVALID
    joints: tuple[JointState, ...] = (JointState(),) * 7
    cartesian: tuple[float, ...] = (0.0,) * 6


_build_joint_cmd = message_builder(JointCmd)
_build_joint_cmds = message_builder(JointCmds)
_build_send_cmd = message_builder(SendCmd)
_build_joint_state = message_builder(JointState)
_build_recv_state = message_builder(RecvState)


def _check(frame: bytes, size: int, what: str) -> bytes:
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise Z1CodecError(f"{what}: expected bytes, got {type(frame).__name__}")
    frame = bytes(frame)
    if len(frame) != size:
        raise Z1CodecError(f"{what}: length {len(frame)} bytes, expected {size}")
    if frame[:2] != HEAD:
        raise Z1CodecError(f"{what}: head {frame[:2].hex()}, expected feff")
    return frame


def _pack(s: struct.Struct, values: list[object], what: str) -> bytes:
    try:
        return s.pack(*values)
    except (struct.error, OverflowError, TypeError) as exc:
        raise Z1CodecError(f"{what}: cannot encode: {exc}") from exc


def _encode_payload(payload: Payload) -> bytes:
    if isinstance(payload, JointCmds):
        if len(payload.joints) != 7:
            raise Z1CodecError(
                f"SendCmd.payload.joints: need 7 JointCmd (6 joints + gripper), got {len(payload.joints)}"
            )
        values: list[object] = []
        for j in payload.joints:
            values += [j.t, j.w, j.pos, j.kp, j.kw]
        if not all_finite(values):
            raise Z1CodecError("SendCmd.payload.joints: every value must be finite")
        return _pack(_JOINT_CMDS, values, "SendCmd.joints")
    if isinstance(payload, TrajCmd):
        if len(payload.posture0) != 6 or len(payload.posture1) != 6:
            raise Z1CodecError("SendCmd.payload: posture0 and posture1 need 6 values (roll, pitch, yaw, x, y, z)")
        floats = (*payload.posture0, *payload.posture1, payload.gripper_pos, payload.max_speed, payload.stop_time)
        if not all_finite(floats):
            raise Z1CodecError("SendCmd.payload: every TrajCmd float must be finite")
        body = _pack(_TRAJ, [int(payload.traj_type), *floats, payload.traj_order], "SendCmd.traj")
        return body + bytes(UNION_SIZE - len(body))
    if isinstance(payload, StateName):
        try:
            raw = payload.name.encode("ascii")
        except UnicodeEncodeError:
            raise Z1CodecError(f"SendCmd.payload.name: {payload.name!r} is not ASCII") from None
        if len(raw) > NAME_SIZE or b"\0" in raw:
            raise Z1CodecError(f"SendCmd.payload.name: {payload.name!r} must be <= {NAME_SIZE} bytes without NUL")
        return raw + bytes(UNION_SIZE - len(raw))
    raise Z1CodecError(f"SendCmd.payload: unknown payload type {type(payload).__name__}")


def encode_send_cmd(cmd: SendCmd) -> bytes:
    """SendCmd -> 147-byte frame."""
    header = _pack(_SEND_HDR, [HEAD, int(cmd.state), int(cmd.track)], "SendCmd")
    return header + _encode_payload(cmd.payload)


def decode_send_cmd(frame: bytes, form: UnionForm | None = None) -> SendCmd:
    """147-byte frame -> SendCmd; the union is read as `form` (default: per the FSM state)."""
    frame = _check(frame, SEND_CMD_SIZE, "SendCmd")
    _, state, track = _SEND_HDR.unpack_from(frame)
    body = frame[_SEND_HDR.size :]
    form = form or union_form_for(state)
    payload: Payload
    if form == "joints":
        v = _JOINT_CMDS.unpack(body)
        b = _build_joint_cmd
        payload = _build_joint_cmds((b(*v[0:5]), b(*v[5:10]), b(*v[10:15]), b(*v[15:20]), b(*v[20:25]), b(*v[25:30]),
                                     b(*v[30:35])))  # fmt: skip
    elif form == "traj":
        v = _TRAJ.unpack_from(body)
        payload = TrajCmd(v[0], v[1:7], v[7:13], v[13], v[14], v[15], v[16])
    elif form == "name":
        raw = body[:NAME_SIZE].split(b"\0", 1)[0]
        try:
            payload = StateName(raw.decode("ascii"))
        except UnicodeDecodeError:
            raise Z1CodecError(f"SendCmd.name: label bytes {raw.hex()} are not ASCII") from None
    else:
        raise Z1CodecError(f"decode_send_cmd: unknown union form {form!r}")
    return _build_send_cmd(state, track, payload)


_PAIR_BYTES: dict[int, tuple[tuple[MotorStatus, ...], bytes]] = {}


def _motor_pair_bytes(motors: tuple[MotorStatus, ...]) -> bytes:
    """One joint's two motor states as their 6 wire bytes, remembered per tuple object: the
    stand-in and the decoder share one tuple per distinct pair, so a frame rarely packs one.
    By identity, and only for tuples (immutable; the statuses are frozen); an entry keeps its
    tuple alive, so no other object can take its id while it is remembered."""
    hit = _PAIR_BYTES.get(id(motors))
    if hit is not None and hit[0] is motors:
        return hit[1]
    if len(motors) != 2:
        raise Z1CodecError(f"RecvState.joints[].motors: need 2 motor states, got {len(motors)}")
    a, b = motors
    raw = _pack(_MOTOR_PAIR, [a.temperature, a.error, a.connection_bits, b.temperature, b.error, b.connection_bits],
                "RecvState.joints[].motors")  # fmt: skip
    if type(motors) is tuple:
        if len(_PAIR_BYTES) >= 256:
            _PAIR_BYTES.clear()
        _PAIR_BYTES[id(motors)] = (motors, raw)
    return raw


def encode_recv_state(state: RecvState) -> bytes:
    """RecvState -> 208-byte frame."""
    joints = state.joints
    if len(joints) != 7 or len(state.cartesian) != 6:
        raise Z1CodecError(
            f"RecvState: need 7 joints and 6 cartesian values, got {len(state.joints)}, {len(state.cartesian)}"
        )
    return encode_recv_fields(state.state, [j.t for j in joints], [j.w for j in joints], [j.acc for j in joints],
                              [j.pos for j in joints], [j.motors for j in joints], state.cartesian)  # fmt: skip


def encode_recv_fields(
    state: int,
    t: Sequence[float],
    w: Sequence[float],
    acc: Sequence[float],
    pos: Sequence[float],
    motors: Sequence[tuple[MotorStatus, ...]],
    cartesian: Sequence[float],
) -> bytes:
    """The frame of `RecvState(state, joints, cartesian)` from the joints' values, 7 of each
    (torque N m, velocity rad/s, acceleration rad/s^2, position rad, the two motor states):
    what a controller sends every 2 ms, without building the seven `JointState`s first."""
    if not (len(t) == len(w) == len(acc) == len(pos) == len(motors) == 7) or len(cartesian) != 6:
        raise Z1CodecError("RecvState: need 7 values of each joint field and 6 cartesian values")
    pair = _motor_pair_bytes
    values: list[object] = [HEAD, int(state)]
    for i in range(7):
        values += (t[i], w[i], acc[i], pos[i], pair(motors[i]))
    values += cartesian
    return _pack(_RECV_KEYED, values, "RecvState")


@functools.lru_cache(maxsize=256)
def motor_status(temperature: int, error: int, connection_bits: int) -> MotorStatus:
    """A `MotorStatus`, memoised: a healthy arm repeats the same few every 2 ms frame (frozen,
    so one instance is shared safely)."""
    return MotorStatus(temperature, error, connection_bits)


_MOTOR_PAIRS: dict[bytes, tuple[MotorStatus, MotorStatus]] = {}


def motor_pair(raw: bytes) -> tuple[MotorStatus, MotorStatus]:
    """The two `MotorStatus` of one joint from its 6 wire bytes, shared like `motor_status`."""
    pair = _MOTOR_PAIRS.get(raw)
    if pair is None:
        if len(_MOTOR_PAIRS) >= 256:  # a faulty arm may report many; keep the table small
            _MOTOR_PAIRS.clear()
        m = _MOTOR_PAIR.unpack(raw)
        pair = _MOTOR_PAIRS[raw] = (motor_status(m[0], m[1], m[2]), motor_status(m[3], m[4], m[5]))
    return pair


RECV_T, RECV_W, RECV_ACC, RECV_POS, RECV_MOTORS = (slice(k, 37, 5) for k in range(2, 7))
"""Where each joint field lies in `unpack_recv_state`'s tuple (7 values each, gripper last)."""
RECV_STATE, RECV_CARTESIAN = 1, slice(37, 43)


def unpack_recv_state(frame: bytes) -> tuple[Any, ...]:
    """208-byte frame -> its fields as one flat tuple, without building messages (a driver
    reads one every 2 ms): index `RECV_STATE` the FSM state, slices `RECV_T`, `RECV_W`,
    `RECV_ACC`, `RECV_POS` the joints' torque, velocity, acceleration and position, `RECV_MOTORS`
    each joint's two motor states as 6 raw bytes (`motor_pair`), `RECV_CARTESIAN` the six
    cartesian values. Raises Z1CodecError as `decode_recv_state` does."""
    return _RECV_KEYED.unpack(_check(frame, RECV_STATE_SIZE, "RecvState"))


def decode_recv_state(frame: bytes) -> RecvState:
    """208-byte frame -> RecvState; raises Z1CodecError on wrong length or head."""
    v = unpack_recv_state(frame)
    build, pair = _build_joint_state, motor_pair
    joints = (
        build(v[2], v[3], v[4], v[5], pair(v[6])), build(v[7], v[8], v[9], v[10], pair(v[11])),
        build(v[12], v[13], v[14], v[15], pair(v[16])), build(v[17], v[18], v[19], v[20], pair(v[21])),
        build(v[22], v[23], v[24], v[25], pair(v[26])), build(v[27], v[28], v[29], v[30], pair(v[31])),
        build(v[32], v[33], v[34], v[35], pair(v[36])),
    )  # fmt: skip
    return _build_recv_state(v[1], joints, v[37:43])
