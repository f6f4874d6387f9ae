"""Pure wire codecs: bytes <-> typed, frozen messages. No I/O, no clocks, no state.

Each codec family raises only its own subclass of :class:`CodecError` on bad input (wrong
length, wrong head, CRC mismatch, value out of the encodable range), never IndexError or
struct.error, so a driver can reject and count a bad frame with one `except`.

- :mod:`drivers.codecs.b1`: Unitree B1 high level (HighCmd 145 B, HighState 1139 B).
- :mod:`drivers.codecs.z1`: Unitree Z1 V2 SDK (SendCmd 147 B, RecvState 208 B).
- :mod:`drivers.codecs.gom8010`: Unitree GO-M8010-6 RS-485 motor (17 B command, 16 B reply).
- :mod:`drivers.codecs.mit`: "MIT mode" CAN actuator frames.
"""

from __future__ import annotations


class CodecError(ValueError):
    """A frame could not be decoded or a message could not be encoded; says which and why."""


class B1CodecError(CodecError):
    """Bad B1 high-level frame or message."""


class Z1CodecError(CodecError):
    """Bad Z1 SDK frame or message."""


class MotorCodecError(CodecError):
    """Bad GO-M8010-6 or MIT-mode motor frame or message."""


__all__ = ["CodecError", "B1CodecError", "Z1CodecError", "MotorCodecError"]
