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

import dataclasses
import math
from typing import Any, Callable, TypeVar

M = TypeVar("M")


class CodecError(ValueError):
    """A frame could not be decoded or a message could not be encoded; says which and why."""


class B1CodecError(CodecError):
    """Bad B1 high-level frame or message."""


class Z1CodecError(CodecError):
    """Bad Z1 SDK frame or message."""


class MotorCodecError(CodecError):
    """Bad GO-M8010-6 or MIT-mode motor frame or message."""


def all_finite(values: "list[object] | tuple[object, ...]") -> bool:
    """True if every value is a finite number (False for NaN, inf, or anything not a number)."""
    try:
        return all(map(math.isfinite, values))  # type: ignore[arg-type]
    except TypeError:
        return False


def message_builder(cls: type[M]) -> Callable[..., M]:
    """A positional constructor for frozen message dataclass `cls` that skips `__init__`.

    A frozen dataclass's `__init__` sets each field through `object.__setattr__`; for the
    decoders, which fill every field from the frame at 500 Hz, that is most of a decode. The
    builder writes the instance's `__dict__` directly: same object, same equality and hash.
    Only for classes without `__post_init__` or slots; arguments in field order, all required.
    """
    if not dataclasses.is_dataclass(cls) or hasattr(cls, "__post_init__") or hasattr(cls, "__slots__"):
        raise TypeError(f"message_builder: {cls!r} must be a plain frozen dataclass")
    names = tuple(f.name for f in dataclasses.fields(cls))
    new = object.__new__

    def build(*values: Any) -> M:
        if len(values) != len(names):
            raise TypeError(f"{cls.__name__}: need {len(names)} values, got {len(values)}")
        obj = new(cls)
        obj.__dict__.update(zip(names, values))
        return obj

    build.__name__ = f"build_{cls.__name__}"
    return build


__all__ = ["CodecError", "B1CodecError", "Z1CodecError", "MotorCodecError", "all_finite", "message_builder"]
