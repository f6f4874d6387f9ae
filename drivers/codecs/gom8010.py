"""Unitree GO-M8010-6 RS-485 motor frames (17-byte command, 16-byte reply), CRC-16/KERMIT.

All values are rotor side (gear ratio 6.33 lives in the driver). Fixed-point scalings:
tau x256 (i16), dq / 2pi x256 (i16), q / 2pi x32768 (i32), kp and kd / 25.6 x32768 (u16),
rounded to nearest; out-of-range values are clamped to the encodable range, as the vendor does.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

from drivers.codecs import MotorCodecError
from drivers.codecs.crc import crc16_kermit

CMD_HEAD = b"\xfe\xee"
REPLY_HEAD = b"\xfd\xee"  # seen in third-party code; unconfirmed by Unitree
CMD_SIZE = 17
REPLY_SIZE = 16
BROADCAST_ID = 15
TWO_PI = 2.0 * math.pi
TAU_MAX = 127.99
DQ_MAX = 804.0
GAIN_MAX = 25.599

_CMD = struct.Struct("<2sBhhiHH")
_REPLY = struct.Struct("<2sBhhibH")
assert _CMD.size == CMD_SIZE - 2 and _REPLY.size == REPLY_SIZE - 2


class MotorStatusMode(enum.IntEnum):
    """Mode-byte status bits 4-6."""

    LOCK = 0
    FOC = 1
    CALIBRATE = 2


class MotorFault(enum.IntEnum):
    """Reply error code (bits 0-2 of the last u16)."""

    OK = 0
    OVERHEAT = 1
    OVERCURRENT = 2
    OVERVOLTAGE = 3
    ENCODER = 4


@dataclass(frozen=True)
class GoCommand:
    """Rotor-side command: id 0..15 (15 broadcast, no reply), status MotorStatusMode,
    tau N m, dq rad/s, q rad, kp, kd."""

    motor_id: int = 0
    status: int = MotorStatusMode.FOC
    tau: float = 0.0
    dq: float = 0.0
    q: float = 0.0
    kp: float = 0.0
    kd: float = 0.0


@dataclass(frozen=True)
class GoReply:
    """Rotor-side reply: tau N m, dq rad/s, q rad, temperature degC, error MotorFault, foot force raw."""

    motor_id: int = 0
    status: int = MotorStatusMode.FOC
    tau: float = 0.0
    dq: float = 0.0
    q: float = 0.0
    temperature: int = 0
    error: int = MotorFault.OK
    force: int = 0


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _mode_byte(motor_id: int, status: int) -> int:
    if not 0 <= motor_id <= 15:
        raise MotorCodecError(f"GO-M8010-6: motor_id {motor_id} outside 0..15")
    if not 0 <= status <= 7:
        raise MotorCodecError(f"GO-M8010-6: status {status} outside 0..7")
    return (motor_id & 0x0F) | ((status & 0x07) << 4)


def _finite(what: str, **values: float) -> None:
    for name, v in values.items():
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MotorCodecError(f"{what}.{name}: must be a finite number, got {v!r}")


def encode_command(cmd: GoCommand) -> bytes:
    """GoCommand -> 17-byte frame."""
    _finite("GoCommand", tau=cmd.tau, dq=cmd.dq, q=cmd.q, kp=cmd.kp, kd=cmd.kd)
    mode = _mode_byte(cmd.motor_id, cmd.status)
    tau = round(_clamp(cmd.tau, -TAU_MAX, TAU_MAX) * 256)
    dq = round(_clamp(cmd.dq, -DQ_MAX, DQ_MAX) / TWO_PI * 256)
    q = round(cmd.q / TWO_PI * 32768)
    if not -(2**31) <= q < 2**31:
        raise MotorCodecError(f"GoCommand.q: {cmd.q} rad does not fit the i32 position field")
    kp = round(_clamp(cmd.kp, 0.0, GAIN_MAX) / 25.6 * 32768)
    kd = round(_clamp(cmd.kd, 0.0, GAIN_MAX) / 25.6 * 32768)
    body = _CMD.pack(CMD_HEAD, mode, tau, dq, q, kp, kd)
    return body + crc16_kermit(body).to_bytes(2, "little")


def _check(frame: bytes, size: int, head: bytes, what: str) -> bytes:
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise MotorCodecError(f"{what}: expected bytes, got {type(frame).__name__}")
    frame = bytes(frame)
    if len(frame) != size:
        raise MotorCodecError(f"{what}: length {len(frame)} bytes, expected {size}")
    if frame[:2] != head:
        raise MotorCodecError(f"{what}: head {frame[:2].hex()}, expected {head.hex()}")
    stored = int.from_bytes(frame[-2:], "little")
    computed = crc16_kermit(frame[:-2])
    if stored != computed:
        raise MotorCodecError(f"{what}: CRC mismatch (frame {stored:#06x}, computed {computed:#06x})")
    return frame


def decode_command(frame: bytes) -> GoCommand:
    """17-byte frame -> GoCommand (what a motor or stand-in reads)."""
    frame = _check(frame, CMD_SIZE, CMD_HEAD, "GO-M8010-6 command")
    _, mode, tau, dq, q, kp, kd = _CMD.unpack_from(frame)
    return GoCommand(mode & 0x0F, (mode >> 4) & 0x07, tau / 256, dq * TWO_PI / 256, q * TWO_PI / 32768,
                     kp * 25.6 / 32768, kd * 25.6 / 32768)  # fmt: skip


def encode_reply(reply: GoReply) -> bytes:
    """GoReply -> 16-byte frame (what a motor or stand-in sends)."""
    _finite("GoReply", tau=reply.tau, dq=reply.dq, q=reply.q)
    mode = _mode_byte(reply.motor_id, reply.status)
    if not 0 <= reply.error <= 7 or not 0 <= reply.force < 4096:
        raise MotorCodecError(f"GoReply: error {reply.error} must be 0..7 and force {reply.force} 0..4095")
    if not -128 <= reply.temperature <= 127:
        raise MotorCodecError(f"GoReply.temperature: {reply.temperature} outside i8")
    tau = round(_clamp(reply.tau * 256, -32768, 32767))
    dq = round(_clamp(reply.dq / TWO_PI * 256, -32768, 32767))
    q = round(reply.q / TWO_PI * 32768)
    if not -(2**31) <= q < 2**31:
        raise MotorCodecError(f"GoReply.q: {reply.q} rad does not fit the i32 position field")
    body = _REPLY.pack(REPLY_HEAD, mode, tau, dq, q, reply.temperature, (reply.error & 0x7) | (reply.force << 3))
    return body + crc16_kermit(body).to_bytes(2, "little")


def decode_reply(frame: bytes) -> GoReply:
    """16-byte frame -> GoReply; raises MotorCodecError on length, head or CRC."""
    frame = _check(frame, REPLY_SIZE, REPLY_HEAD, "GO-M8010-6 reply")
    _, mode, tau, dq, q, temp, bits = _REPLY.unpack_from(frame)
    return GoReply(mode & 0x0F, (mode >> 4) & 0x07, tau / 256, dq * TWO_PI / 256, q * TWO_PI / 32768, temp,
                   bits & 0x7, (bits >> 3) & 0xFFF)  # fmt: skip


def is_valid_reply(frame: bytes) -> bool:
    """Cheap check for the serial frame finder's resynchronisation."""
    return (
        len(frame) == REPLY_SIZE
        and frame[:2] == REPLY_HEAD
        and crc16_kermit(frame[:-2]) == int.from_bytes(frame[-2:], "little")
    )


def is_valid_command(frame: bytes) -> bool:
    return (
        len(frame) == CMD_SIZE
        and frame[:2] == CMD_HEAD
        and crc16_kermit(frame[:-2]) == int.from_bytes(frame[-2:], "little")
    )
