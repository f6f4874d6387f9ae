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
import functools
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


_MISSING = object()


def message_builder(cls: type[M]) -> Callable[..., M]:
    """A positional constructor for frozen message dataclass `cls` that skips `__init__`.

    A frozen dataclass's `__init__` sets each field through `object.__setattr__`; for the
    decoders, which fill every field from the frame at 500 Hz, that is most of a decode. The
    builder writes the instance's `__dict__` directly: same object, same equality and hash.
    Only for classes without `__post_init__` or slots; arguments in field order, all required.

    Its source is generated per class, as `dataclasses` generates `__init__`: one dictionary
    store per field costs half of a generic loop over the names.
    """
    if not dataclasses.is_dataclass(cls) or hasattr(cls, "__post_init__") or hasattr(cls, "__slots__"):
        raise TypeError(f"message_builder: {cls!r} must be a plain frozen dataclass")
    names = tuple(f.name for f in dataclasses.fields(cls))
    if not names or any(n.startswith("_b_") for n in names):
        raise TypeError(f"message_builder: {cls!r} needs fields whose names do not start with _b_")

    def wrong_count(*given: Any) -> TypeError:
        got = sum(1 for v in given if v is not _MISSING)
        return TypeError(f"{cls.__name__}: need {len(names)} values, got {got}")

    params = ", ".join(f"{n}=_b_missing" for n in names)
    stores = "".join(f"    _b_d[{n!r}] = {n}\n" for n in names)
    source = (
        f"def build_{cls.__name__}({params}, *_b_extra):\n"
        f"    if _b_extra or {names[-1]} is _b_missing:\n"
        f"        raise _b_wrong({', '.join(names)}, *_b_extra)\n"
        f"    _b_o = _b_new(_b_cls)\n"
        f"    _b_d = _b_o.__dict__\n"
        f"{stores}"
        f"    return _b_o\n"
    )
    namespace: dict[str, Any] = {
        "_b_new": object.__new__,
        "_b_cls": cls,
        "_b_missing": _MISSING,
        "_b_wrong": wrong_count,
    }
    exec(source, namespace)  # generated from the dataclass's own field names (identifiers)
    return namespace[f"build_{cls.__name__}"]  # type: ignore[no-any-return]


F = TypeVar("F", bound=Callable[..., Any])


def last_frame_memo(decode: F) -> F:
    """`decode(frame, *args)` that remembers its last answer; one per receiver.

    A held command (or a robot standing still) repeats byte-identical frames every 2 ms cycle;
    comparing a frame with the previous one is a `memcmp`, decoding it costs microseconds.
    Sound because decoders are pure and messages frozen: an equal frame (and equal extra
    arguments) gives an equal message, and one frozen message is safely shared. Only `bytes`
    frames are remembered (a bytearray could change after the call); a frame that fails to
    decode raises as before and is never remembered, so a corrupted copy of a good frame is
    still rejected. The slot is swapped as one tuple: concurrent callers at worst miss it.
    Give each receiver its own (the codec's own benchmarks keep measuring real decodes).
    """
    slot: list[tuple[object, tuple[object, ...], object]] = [(None, (), None)]

    @functools.wraps(decode)
    def memoised(frame: bytes, *args: object) -> object:
        last_frame, last_args, last_message = slot[0]
        if type(frame) is bytes and frame == last_frame and args == last_args:
            return last_message
        message = decode(frame, *args)
        if type(frame) is bytes:
            slot[0] = (frame, args, message)
        return message

    return memoised  # type: ignore[return-value]


__all__ = ["CodecError", "B1CodecError", "Z1CodecError", "MotorCodecError", "all_finite", "last_frame_memo",
           "message_builder"]  # fmt: skip
