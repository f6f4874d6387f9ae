"""`message_builder`: the decoders' fast constructor makes the same messages as `__init__`."""

from __future__ import annotations

import dataclasses

import pytest

from drivers.codecs import message_builder
from drivers.codecs.b1 import HighState, ImuState
from drivers.codecs.z1 import JointState, MotorStatus, RecvState


def test_a_built_message_equals_and_hashes_like_the_constructed_one() -> None:
    build = message_builder(JointState)
    motors = (MotorStatus(31, 0, 0), MotorStatus(30, 2, 64))
    built, constructed = build(0.5, -1.0, 0.0, 0.25, motors), JointState(0.5, -1.0, 0.0, 0.25, motors)
    assert built == constructed and hash(built) == hash(constructed) and repr(built) == repr(constructed)
    with pytest.raises(dataclasses.FrozenInstanceError):
        built.pos = 1.0  # type: ignore[misc]


def test_fields_go_in_declaration_order_and_all_are_required() -> None:
    imu = message_builder(ImuState)((1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (0.0, 0.0, 9.81), (0.0, 0.0, 1.0), 30)
    assert imu.rpy == (0.0, 0.0, 1.0) and imu.temperature == 30
    with pytest.raises(TypeError, match="need 3 values, got 2"):
        message_builder(RecvState)(0, ())


def test_only_plain_frozen_dataclasses_can_be_built() -> None:
    @dataclasses.dataclass(frozen=True)
    class Checked:
        x: int

        def __post_init__(self) -> None:
            assert self.x > 0

    for cls in (dict, Checked):
        with pytest.raises(TypeError, match="plain frozen dataclass"):
            message_builder(cls)  # type: ignore[arg-type]
    assert message_builder(HighState).__name__ == "build_HighState"
