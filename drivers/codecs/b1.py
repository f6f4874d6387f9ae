"""Unitree B1 high-level wire format (legged SDK v3.8.3, branch B1): HighCmd and HighState.

Little-endian, packed. Both frames start with head ``FE EF`` and level flag ``0xEE`` and end with
a Unitree CRC-32 (see :func:`drivers.codecs.crc.unitree_crc32`). On receive both the plain and
the "encrypted" CRC form are accepted; :attr:`HighState.encrypted_crc` / :attr:`HighCmd.encrypted_crc`
record which one a frame carried so that re-encoding reproduces it byte for byte.
Field names are the SDK's, in snake_case.
"""

from __future__ import annotations

import enum
import functools
import struct
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Sequence

from drivers.codecs import B1CodecError, all_finite, message_builder
from drivers.codecs.crc import LastCrc, unitree_crc32_encrypted

HEAD = b"\xfe\xef"
LEVEL_HIGH = 0xEE
HIGH_CMD_SIZE = 145
HIGH_STATE_SIZE = 1139
BMS_OFF_BYTE = 0xA5  # switches the battery off: never encoded
_CMD_CRC_COVER, _CMD_CRC_AT = 140, 141
_STATE_CRC_COVER, _STATE_CRC_AT = 1132, 1135

_CMD = struct.Struct("<2sBB2I2IHBBBff2f3f2ff2f2fB3s12s40sII")
_STATE = struct.Struct("<2sBB2I2IH" + "4f3f3f3fb" + "B7fb2I" * 20 + "4BiH8b8b30H" + "4h4hBfBf3ff3ff4f12f12f40sII")
assert _CMD.size == HIGH_CMD_SIZE and _STATE.size == HIGH_STATE_SIZE


class B1Mode(enum.IntEnum):
    """HighCmd.mode / HighState.mode. There is no mode 3 on the B1."""

    IDLE = 0  # default stand
    FORCE_STAND = 1  # body height + euler
    WALK = 2  # velocity + yaw speed
    PATH = 4  # reserved
    STAND_DOWN = 5
    STAND_UP = 6
    DAMPING = 7
    RECOVERY = 9


class GaitType(enum.IntEnum):
    IDLE = 0
    TROT = 1
    TROT_RUNNING = 2
    CLIMB_STAIR = 3
    TROT_OBSTACLE = 4


class SpeedLevel(enum.IntEnum):
    LOW = 0
    MEDIUM = 1
    HIGH = 2


F2 = tuple[float, float]
F3 = tuple[float, float, float]
F4 = tuple[float, float, float, float]


@dataclass(frozen=True)
class HighCmd:
    """One high-level command. Units: m, rad, m/s, rad/s. Deltas are from the B1's nominal
    body height (0.58 m) and foot raise height (0.15 m)."""

    mode: int = B1Mode.IDLE
    gait_type: int = GaitType.IDLE
    speed_level: int = SpeedLevel.LOW
    foot_raise_height: float = 0.0
    body_height: float = 0.0
    position: F2 = (0.0, 0.0)
    euler: F3 = (0.0, 0.0, 0.0)
    velocity: F2 = (0.0, 0.0)
    yaw_speed: float = 0.0
    d_com_xy: F2 = (0.0, 0.0)
    d_stand_foot_xy: F2 = (0.0, 0.0)
    bms_off: int = 0
    bms_reserve: bytes = bytes(3)
    led: bytes = bytes(12)
    wireless_remote: bytes = bytes(40)
    reserve: int = 0
    frame_reserve: int = 0
    sn: tuple[int, int] = (0, 0)
    version: tuple[int, int] = (0, 0)
    band_width: int = 0
    encrypted_crc: bool = field(default=False, compare=False)


@dataclass(frozen=True)
class ImuState:
    """quaternion (w, x, y, z); gyroscope rad/s; accelerometer m/s^2; rpy rad; temperature degC."""

    quaternion: F4 = (1.0, 0.0, 0.0, 0.0)
    gyroscope: F3 = (0.0, 0.0, 0.0)
    accelerometer: F3 = (0.0, 0.0, 0.0)
    rpy: F3 = (0.0, 0.0, 0.0)
    temperature: int = 0


@dataclass(frozen=True)
class MotorState:
    """One leg motor as reported in HighState (rad, rad/s, rad/s^2, N m, degC)."""

    mode: int = 0
    q: float = 0.0
    dq: float = 0.0
    ddq: float = 0.0
    tau_est: float = 0.0
    q_raw: float = 0.0
    dq_raw: float = 0.0
    ddq_raw: float = 0.0
    temperature: int = 0
    reserve: tuple[int, int] = (0, 0)


@dataclass(frozen=True)
class BmsState:
    """Battery: soc %, current mA, cycle count, NTC temperatures degC, cell voltages mV."""

    version_h: int = 0
    version_l: int = 0
    bms_status: int = 0
    soc: int = 0
    current: int = 0
    cycle: int = 0
    bq_ntc: tuple[int, ...] = (0,) * 8
    mcu_ntc: tuple[int, ...] = (0,) * 8
    cell_vol: tuple[int, ...] = (0,) * 30


@dataclass(frozen=True)
class HighState:
    """One high-level state frame. position: odometry (x, y, z) m in the robot's odom frame;
    velocity: (forward, side, up) m/s; yaw_speed rad/s; foot forces raw sensor units."""

    imu: ImuState = ImuState()
    motor_state: tuple[MotorState, ...] = (MotorState(),) * 20
    bms: BmsState = BmsState()
    foot_force: F4 = (0, 0, 0, 0)  # type: ignore[assignment]
    foot_force_est: F4 = (0, 0, 0, 0)  # type: ignore[assignment]
    mode: int = B1Mode.IDLE
    progress: float = 0.0
    gait_type: int = GaitType.IDLE
    foot_raise_height: float = 0.0
    position: F3 = (0.0, 0.0, 0.0)
    body_height: float = 0.0
    velocity: F3 = (0.0, 0.0, 0.0)
    yaw_speed: float = 0.0
    range_obstacle: F4 = (0.0, 0.0, 0.0, 0.0)
    foot_position_2_body: tuple[float, ...] = (0.0,) * 12
    foot_speed_2_body: tuple[float, ...] = (0.0,) * 12
    wireless_remote: bytes = bytes(40)
    reserve: int = 0
    frame_reserve: int = 0
    sn: tuple[int, int] = (0, 0)
    version: tuple[int, int] = (0, 0)
    band_width: int = 0
    encrypted_crc: bool = field(default=False, compare=False)


_build_high_cmd = message_builder(HighCmd)
_build_high_state = message_builder(HighState)
_build_imu = message_builder(ImuState)
_build_motor = message_builder(MotorState)


def _check_frame(frame: bytes, size: int, what: str, cover: int, crc_at: int) -> bool:
    """Validates length, head, level flag and CRC; returns True if the CRC was the encrypted form."""
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise B1CodecError(f"{what}: expected bytes, got {type(frame).__name__}")
    if len(frame) != size:
        raise B1CodecError(f"{what}: length {len(frame)} bytes, expected {size}")
    if frame[0:2] != HEAD:
        raise B1CodecError(f"{what}: head {bytes(frame[0:2]).hex()} , expected feef")
    if frame[2] != LEVEL_HIGH:
        raise B1CodecError(f"{what}: levelFlag {frame[2]:#04x}, expected {LEVEL_HIGH:#04x} (high level)")
    stored = int.from_bytes(frame[crc_at : crc_at + 4], "little")
    plain = _CRCS[size](bytes(frame[:cover]))
    if stored == plain:
        return False
    if stored == unitree_crc32_encrypted(plain):
        return True
    raise B1CodecError(f"{what}: CRC mismatch (frame {stored:#010x}, computed {plain:#010x})")


def _pack(s: struct.Struct, values: Sequence[object], what: str) -> bytes:
    try:
        return s.pack(*values)
    except (struct.error, OverflowError, TypeError) as exc:
        raise B1CodecError(f"{what}: cannot encode: {exc}") from exc


# One remembered CRC per frame type, shared by encode and decode: in lock-step the stand-in's
# HighState is checked by the driver right after it was encoded (same bytes, same CRC).
_CRCS = {HIGH_CMD_SIZE: LastCrc(), HIGH_STATE_SIZE: LastCrc()}


def _finish(buf: bytes, cover: int, crc_at: int, encrypted: bool) -> bytes:
    crc = _CRCS[len(buf)](buf[:cover])
    if encrypted:
        crc = unitree_crc32_encrypted(crc)
    return buf[:crc_at] + crc.to_bytes(4, "little") + buf[crc_at + 4 :]


def encode_high_cmd(cmd: HighCmd) -> bytes:
    """HighCmd -> 145-byte frame with the plain CRC (or encrypted if `cmd.encrypted_crc`)."""
    if cmd.bms_off == BMS_OFF_BYTE:
        raise B1CodecError("HighCmd.bms_off: 0xA5 switches the robot's battery off; refusing to encode it")
    floats = (cmd.foot_raise_height, cmd.body_height, *cmd.position, *cmd.euler, *cmd.velocity, cmd.yaw_speed,
              *cmd.d_com_xy, *cmd.d_stand_foot_xy)  # fmt: skip
    if not all_finite(floats):
        raise B1CodecError(f"HighCmd: every float field must be finite, got {floats}")
    values = [HEAD, LEVEL_HIGH, cmd.frame_reserve, *cmd.sn, *cmd.version, cmd.band_width, int(cmd.mode),
              int(cmd.gait_type), int(cmd.speed_level), *floats, cmd.bms_off, cmd.bms_reserve, cmd.led,
              cmd.wireless_remote, cmd.reserve, 0]  # fmt: skip
    for name, size in (("bms_reserve", 3), ("led", 12), ("wireless_remote", 40)):
        if len(getattr(cmd, name)) != size:
            raise B1CodecError(f"HighCmd.{name}: need {size} bytes, got {len(getattr(cmd, name))}")
    return _finish(_pack(_CMD, values, "HighCmd"), _CMD_CRC_COVER, _CMD_CRC_AT, cmd.encrypted_crc)


def decode_high_cmd(frame: bytes) -> HighCmd:
    """145-byte frame -> HighCmd; raises B1CodecError on wrong length, head, level or CRC."""
    encrypted = _check_frame(frame, HIGH_CMD_SIZE, "HighCmd", _CMD_CRC_COVER, _CMD_CRC_AT)
    v = _CMD.unpack(bytes(frame))
    return _build_high_cmd(
        v[8], v[9], v[10], v[11], v[12], (v[13], v[14]), (v[15], v[16], v[17]), (v[18], v[19]), v[20],
        (v[21], v[22]), (v[23], v[24]), v[25], v[26], v[27], v[28], v[29], v[2], (v[3], v[4]), (v[5], v[6]), v[7],
        encrypted,
    )  # fmt: skip


_MOTORS_AT, _MOTORS_END = 75, 835
_BMS_END = 921
# HighState in four packed parts (their concatenation is `_STATE`): the leg motors and the
# battery block are packed (and unpacked) apart from the rest because they rarely change.
_STATE_HEAD = struct.Struct("<2sBB2I2IH4f3f3f3fb")
_MOTOR = struct.Struct("<" + "B7fb2I" * 20)
_BMS = struct.Struct("<4BiH8b8b30H")
_STATE_TAIL = struct.Struct("<4h4hBfBf3ff3ff4f12f12f40sII")
assert (_STATE_HEAD.size, _STATE_HEAD.size + _MOTOR.size, _BMS_END - _BMS.size, _BMS_END + _STATE_TAIL.size) == (
    _MOTORS_AT,
    _MOTORS_END,
    _MOTORS_END,
    HIGH_STATE_SIZE,
)


class _LastPacked:
    """The packed bytes of the last message part seen, reused while the same object is sent again.

    A robot that is not moving its legs (and the simulator's stand-in) sends one motor tuple
    and one battery state frame after frame. Identity, not equality: the parts are frozen
    (tuples of frozen dataclasses), and comparing would cost as much as packing. The slot
    keeps the object alive, so its id cannot be reused by another one.
    """

    def __init__(self, pack: Callable[[Any], bytes]) -> None:
        self._pack = pack
        self._slot: tuple[object, bytes] = (None, b"")

    def __call__(self, part: Any) -> bytes:
        last, packed = self._slot
        if part is last:
            return packed
        packed = self._pack(part)
        self._slot = (part, packed)
        return packed


def _pack_motors(motors: tuple[MotorState, ...]) -> bytes:
    values: list[object] = []
    for m in motors:
        values += [m.mode, m.q, m.dq, m.ddq, m.tau_est, m.q_raw, m.dq_raw, m.ddq_raw, m.temperature, *m.reserve]
    return _pack(_MOTOR, values, "HighState.motor_state")


def _pack_bms(bms: BmsState) -> bytes:
    return _pack(_BMS, [bms.version_h, bms.version_l, bms.bms_status, bms.soc, bms.current, bms.cycle,
                        *bms.bq_ntc, *bms.mcu_ntc, *bms.cell_vol], "HighState.bms")  # fmt: skip


_packed_motors = _LastPacked(_pack_motors)
_packed_bms = _LastPacked(_pack_bms)


def encode_high_state(state: HighState) -> bytes:
    """HighState -> 1139-byte frame (CRC form per `state.encrypted_crc`)."""
    if len(state.motor_state) != 20:
        raise B1CodecError(f"HighState.motor_state: need 20 motors, got {len(state.motor_state)}")
    if len(state.wireless_remote) != 40:
        raise B1CodecError(f"HighState.wireless_remote: need 40 bytes, got {len(state.wireless_remote)}")
    imu = state.imu
    head = [HEAD, LEVEL_HIGH, state.frame_reserve, *state.sn, *state.version, state.band_width, *imu.quaternion,
            *imu.gyroscope, *imu.accelerometer, *imu.rpy, imu.temperature]  # fmt: skip
    tail = [*state.foot_force, *state.foot_force_est, int(state.mode), state.progress, int(state.gait_type),
            state.foot_raise_height, *state.position, state.body_height, *state.velocity, state.yaw_speed,
            *state.range_obstacle, *state.foot_position_2_body, *state.foot_speed_2_body, state.wireless_remote,
            state.reserve, 0]  # fmt: skip
    return pack_high_state(head, state.motor_state, state.bms, tail, state.encrypted_crc)


def pack_high_state(
    head: Sequence[Any], motors: tuple[MotorState, ...], bms: BmsState, tail: Sequence[Any], encrypted: bool
) -> bytes:
    """The inverse of `unpack_high_state`: the frame from the head and tail values in its layout
    (head from the ``FE EF`` head to the IMU's temperature, tail from the foot forces to the
    CRC slot, whose value is ignored), the 20 leg motors and the battery; the CRC computed
    (the encrypted form if `encrypted`). For a sender that has the values at hand (the
    simulator's stand-in, every 2 ms): no messages to build and read back."""
    if len(motors) != 20:
        raise B1CodecError(f"HighState.motor_state: need 20 motors, got {len(motors)}")
    if len(tail) != _TAIL_VALUES:
        raise B1CodecError(f"HighState: need {_TAIL_VALUES} tail values, got {len(tail)}")
    remote = tail[TAIL_WIRELESS_REMOTE]
    if not isinstance(remote, bytes) or len(remote) != 40:  # struct would pad or cut it silently
        raise B1CodecError(f"HighState.wireless_remote: need 40 bytes, got {remote!r}")
    packed_head = _pack(_STATE_HEAD, head, "HighState")
    packed_tail = _pack(_STATE_TAIL, tail, "HighState")
    body = b"".join((packed_head, _packed_motors(motors), _packed_bms(bms), packed_tail))
    return _finish(body, _STATE_CRC_COVER, _STATE_CRC_AT, encrypted)


@functools.lru_cache(maxsize=8)
def _decode_motors(raw: bytes) -> tuple[MotorState, ...]:
    # Memoised on the raw bytes: a standing robot (and the simulator) repeats them frame after
    # frame, and building 20 frozen dataclasses is most of a HighState decode.
    v = _MOTOR.unpack(raw)
    build = _build_motor
    return tuple([
        build(v[i], v[i + 1], v[i + 2], v[i + 3], v[i + 4], v[i + 5], v[i + 6], v[i + 7], v[i + 8], (v[i + 9], v[i + 10]))
        for i in range(0, 220, 11)
    ])  # fmt: skip


@functools.lru_cache(maxsize=8)
def _decode_bms(raw: bytes) -> BmsState:
    b = _BMS.unpack(raw)
    return BmsState(b[0], b[1], b[2], b[3], b[4], b[5], b[6:14], b[14:22], b[22:52])


# Where `unpack_high_state`'s values lie: in the head tuple (IMU) ...
HEAD_QUATERNION, HEAD_GYROSCOPE, HEAD_ACCELEROMETER, HEAD_RPY = (
    slice(8, 12),
    slice(12, 15),
    slice(15, 18),
    slice(18, 21),
)
# ... and in the tail tuple (everything after the battery block).
TAIL_FOOT_FORCE, TAIL_MODE, TAIL_PROGRESS, TAIL_GAIT_TYPE, TAIL_FOOT_RAISE_HEIGHT = slice(0, 4), 8, 9, 10, 11
TAIL_POSITION, TAIL_BODY_HEIGHT, TAIL_VELOCITY, TAIL_YAW_SPEED = slice(12, 15), 15, slice(16, 19), 19
TAIL_WIRELESS_REMOTE = 48
_TAIL_VALUES = len(_STATE_TAIL.unpack(bytes(_STATE_TAIL.size)))  # 51, the CRC slot last
_SOC_AT = _MOTORS_END + 3  # BmsState.soc: the battery block's fourth byte


def unpack_high_state(frame: bytes) -> tuple[tuple[Any, ...], tuple[Any, ...], int]:
    """1139-byte frame -> (head, tail, soc) without building messages (a driver reads one every
    2 ms): head holds the IMU (`HEAD_QUATERNION`, `HEAD_GYROSCOPE`, `HEAD_ACCELEROMETER`,
    `HEAD_RPY`), tail the rest after the battery block (`TAIL_MODE`, `TAIL_POSITION`, ...), soc
    the battery's %. The leg motors and the rest of the battery block are left packed
    (`decode_high_state` reads every field). Raises B1CodecError as `decode_high_state` does."""
    _check_frame(frame, HIGH_STATE_SIZE, "HighState", _STATE_CRC_COVER, _STATE_CRC_AT)
    return _STATE_HEAD.unpack_from(frame), _STATE_TAIL.unpack_from(frame, _BMS_END), frame[_SOC_AT]


def decode_high_state(frame: bytes) -> HighState:
    """1139-byte frame -> HighState; raises B1CodecError on wrong length, head, level or CRC."""
    encrypted = _check_frame(frame, HIGH_STATE_SIZE, "HighState", _STATE_CRC_COVER, _STATE_CRC_AT)
    frame = bytes(frame)
    v = _STATE_HEAD.unpack_from(frame)
    imu = _build_imu(v[8:12], v[12:15], v[15:18], v[18:21], v[21])
    motors = _decode_motors(frame[_MOTORS_AT:_MOTORS_END])
    bms = _decode_bms(frame[_MOTORS_END:_BMS_END])
    r = _STATE_TAIL.unpack_from(frame, _BMS_END)
    return _build_high_state(
        imu, motors, bms, r[0:4], r[4:8], r[8], r[9], r[10], r[11], r[12:15], r[15], r[16:19], r[19], r[20:24],
        r[24:36], r[36:48], r[48], r[49], v[2], (v[3], v[4]), (v[5], v[6]), v[7], encrypted,
    )  # fmt: skip


def field_names(message_type: type) -> tuple[str, ...]:
    """The snake_case field names of a message dataclass (for CLI/JSON output)."""
    return tuple(f.name for f in fields(message_type))
