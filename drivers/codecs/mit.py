"""The "MIT mode" CAN actuator protocol (8-byte command, 6-byte reply), ranges configurable.

Command: position 16 bits | velocity 12 | kp 12 | kd 12 | torque 12, big-endian bit packing,
each value mapped linearly from [min, max] onto 0..2^bits-1. Reply: motor id, position 16,
velocity 12, torque 12. Special 8-byte frames enter / exit motor mode and set zero.
Quantisation truncates toward the lower code, as the reference firmware's float_to_uint does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.codecs import MotorCodecError

ENTER_MOTOR_MODE = b"\xff" * 7 + b"\xfc"
EXIT_MOTOR_MODE = b"\xff" * 7 + b"\xfd"
SET_ZERO = b"\xff" * 7 + b"\xfe"
SPECIAL_FRAMES = (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, SET_ZERO)
COMMAND_SIZE = 8
REPLY_SIZE = 6


@dataclass(frozen=True)
class MitRanges:
    """Symmetric position (rad), velocity (rad/s), torque (N m) ranges, and kp / kd maxima.
    Defaults are those of the common 12.5 rad / 50 rad/s / 18 N m actuators; set per motor."""

    p_max: float = 12.5
    v_max: float = 50.0
    t_max: float = 18.0
    kp_max: float = 500.0
    kd_max: float = 5.0

    def __post_init__(self) -> None:
        for name in ("p_max", "v_max", "t_max", "kp_max", "kd_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MitRanges.{name}: must be a positive finite number, got {v}")


@dataclass(frozen=True)
class MitCommand:
    """Targets: position rad, velocity rad/s, gains kp (N m/rad), kd (N m s/rad), feed-forward torque N m."""

    position: float = 0.0
    velocity: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    torque: float = 0.0


@dataclass(frozen=True)
class MitReply:
    """Measured position rad, velocity rad/s, torque N m of motor `motor_id`."""

    motor_id: int = 0
    position: float = 0.0
    velocity: float = 0.0
    torque: float = 0.0


def _to_uint(x: float, lo: float, hi: float, bits: int, name: str) -> int:
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        raise MotorCodecError(f"MitCommand.{name}: must be a finite number, got {x!r}")
    x = min(max(x, lo), hi)
    top = (1 << bits) - 1
    return min(int((x - lo) * top / (hi - lo)), top)


def _to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def encode_command(cmd: MitCommand, ranges: MitRanges = MitRanges()) -> bytes:
    """MitCommand -> 8 bytes; values outside the ranges are clamped."""
    r = ranges
    p = _to_uint(cmd.position, -r.p_max, r.p_max, 16, "position")
    v = _to_uint(cmd.velocity, -r.v_max, r.v_max, 12, "velocity")
    kp = _to_uint(cmd.kp, 0.0, r.kp_max, 12, "kp")
    kd = _to_uint(cmd.kd, 0.0, r.kd_max, 12, "kd")
    t = _to_uint(cmd.torque, -r.t_max, r.t_max, 12, "torque")
    return bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF, kd >> 4,
                  ((kd & 0xF) << 4) | (t >> 8), t & 0xFF])  # fmt: skip


def decode_command(frame: bytes, ranges: MitRanges = MitRanges()) -> MitCommand:
    """8 bytes -> MitCommand (a special frame is not a command: MotorCodecError)."""
    if not isinstance(frame, (bytes, bytearray, memoryview)) or len(frame) != COMMAND_SIZE:
        raise MotorCodecError(f"MIT command: need {COMMAND_SIZE} bytes, got {frame!r}")
    b = bytes(frame)
    if b in SPECIAL_FRAMES:
        raise MotorCodecError(f"MIT command: {b.hex()} is a special (mode/zero) frame, not a command")
    r = ranges
    p = (b[0] << 8) | b[1]
    v = (b[2] << 4) | (b[3] >> 4)
    kp = ((b[3] & 0xF) << 8) | b[4]
    kd = (b[5] << 4) | (b[6] >> 4)
    t = ((b[6] & 0xF) << 8) | b[7]
    return MitCommand(_to_float(p, -r.p_max, r.p_max, 16), _to_float(v, -r.v_max, r.v_max, 12),
                      _to_float(kp, 0.0, r.kp_max, 12), _to_float(kd, 0.0, r.kd_max, 12),
                      _to_float(t, -r.t_max, r.t_max, 12))  # fmt: skip


def encode_reply(reply: MitReply, ranges: MitRanges = MitRanges()) -> bytes:
    """MitReply -> 6 bytes (what a motor or stand-in sends)."""
    if not 0 <= reply.motor_id <= 255:
        raise MotorCodecError(f"MitReply.motor_id: {reply.motor_id} outside 0..255")
    r = ranges
    p = _to_uint(reply.position, -r.p_max, r.p_max, 16, "position")
    v = _to_uint(reply.velocity, -r.v_max, r.v_max, 12, "velocity")
    t = _to_uint(reply.torque, -r.t_max, r.t_max, 12, "torque")
    return bytes([reply.motor_id, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF])


def decode_reply(frame: bytes, ranges: MitRanges = MitRanges()) -> MitReply:
    """6 bytes (or more; extra bytes such as temperature are ignored) -> MitReply."""
    if not isinstance(frame, (bytes, bytearray, memoryview)) or not REPLY_SIZE <= len(frame) <= 8:
        raise MotorCodecError(f"MIT reply: need 6..8 bytes, got {frame!r}")
    b = bytes(frame)
    r = ranges
    p = (b[1] << 8) | b[2]
    v = (b[3] << 4) | (b[4] >> 4)
    t = ((b[4] & 0xF) << 8) | b[5]
    return MitReply(b[0], _to_float(p, -r.p_max, r.p_max, 16), _to_float(v, -r.v_max, r.v_max, 12),
                    _to_float(t, -r.t_max, r.t_max, 12))  # fmt: skip


def resolution(ranges: MitRanges = MitRanges()) -> MitCommand:
    """One quantisation step of each command field (for tolerances)."""
    r = ranges
    return MitCommand(2 * r.p_max / 65535, 2 * r.v_max / 4095, r.kp_max / 4095, r.kd_max / 4095, 2 * r.t_max / 4095)
