"""BackUp backs off the way the B1's body has room (on the perception grid), reverse first."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from skills_fakes import fake_context, run

from perception.types import SemanticGrid
from skills.recoveries import BackUp

RES = 0.05


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


class MapPerception:
    """The fake perception plus a fixed grid: the robot at the origin facing +x."""

    def __init__(self, inner, occupancy: np.ndarray) -> None:
        self._inner = inner
        self._grid = SemanticGrid(
            -2.0,
            -2.0,
            RES,
            occupancy,
            np.ones_like(occupancy),
            np.zeros((*occupancy.shape, 0), np.float32),
            np.zeros(occupancy.shape, np.float32),
        )

    def grid(self, affordances=None) -> SemanticGrid:
        return self._grid

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _wall(x_from: float, x_to: float) -> np.ndarray:
    """A wall across the robot's axis between x_from and x_to (m, map; grid from -2 m)."""
    occ = np.zeros((80, 80), bool)
    occ[:, int((x_from + 2.0) / RES) : int((x_to + 2.0) / RES)] = True
    return occ


def _backup_with(occupancy: np.ndarray) -> tuple[BackUp, object, object]:
    ctx, clock, _ = fake_context()
    ctx.perception = MapPerception(ctx.perception, occupancy)  # type: ignore[assignment]
    return BackUp(ctx, distance=0.3, speed=0.15), ctx, clock


def test_back_up_reverses_when_there_is_room_behind() -> None:
    backup, ctx, clock = _backup_with(_wall(0.55, 0.65))  # a wall just ahead of the nose
    assert run(backup, ctx, clock, 20.0) == Status.SUCCESS
    assert ctx.base.x == pytest.approx(-0.3, abs=0.03)
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_back_up_goes_forward_when_the_wall_is_behind() -> None:
    backup, ctx, clock = _backup_with(_wall(-0.65, -0.55))  # the rear touching a wall
    assert run(backup, ctx, clock, 20.0) == Status.SUCCESS
    assert ctx.base.x == pytest.approx(0.3, abs=0.03)


def test_back_up_moves_only_as_far_as_the_clearer_way_allows() -> None:
    occ = _wall(-0.7, -0.6) | _wall(0.75, 0.85)  # 0.15 m of room ahead, 0.05 m behind
    backup, ctx, clock = _backup_with(occ)
    assert run(backup, ctx, clock, 20.0) == Status.SUCCESS
    assert 0.1 <= ctx.base.x <= 0.25


def test_back_up_fails_without_moving_when_boxed_in() -> None:
    backup, ctx, clock = _backup_with(_wall(-0.6, -0.5) | _wall(0.5, 0.6))
    assert run(backup, ctx, clock, 20.0) == Status.FAILURE
    assert "no room" in backup.failure_reason
    assert (ctx.base.x, ctx.base.y) == (0.0, 0.0) and ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_back_up_held_by_an_unmapped_wall_goes_the_other_way() -> None:
    backup, ctx, clock = _backup_with(np.zeros((80, 80), bool))  # the map shows nothing
    real_advance = ctx.base.advance

    def advance(dt: float) -> None:  # a wall right behind the robot the camera never saw
        real_advance(dt)
        ctx.base.x = max(ctx.base.x, 0.0)

    ctx.base.advance = advance
    assert run(backup, ctx, clock, 30.0) == Status.SUCCESS
    assert ctx.base.x == pytest.approx(0.3, abs=0.03)
