"""Standoff goal selection: where the base stands to work at a receptacle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import ndimage

from motion.base_goal import ACCEPT_SEPARATION, select_standoff
from motion.grid_planner import GridCosts, GridPlanner
from motion.z1_kinematics import Z1Kinematics
from perception.types import SemanticGrid

RES = 0.05


def test_standoff_prefers_observed_ground_to_the_far_side_of_an_unseen_wall() -> None:
    """A sideboard against a room's wall: the wall's far side is unobserved, and the planner's
    unknown margin reaches it round the outside; the goal must be on the seen side."""
    occ = np.zeros((100, 100), bool)
    occ[40:64, 56:65] = True  # the sideboard, x = 2.8 .. 3.25 (origin -0 .. 5 m)
    known = np.zeros((100, 100), bool)
    known[:, :66] = True  # everything west of x = 3.3 is mapped; the wall behind it is not
    cost = np.where(ndimage.distance_transform_edt(~occ) * RES <= 0.3, np.inf, 0.0).astype(np.float32)
    grid = SemanticGrid(0.0, 0.0, RES, occ, known, np.zeros((100, 100, 0), np.float32), cost)
    target = np.array([3.02, 2.6, 0.85])  # mid-top: the arm reaches it from either side
    # the robot stands on unobserved ground behind (the floor under it is out of view): the far
    # side is the shorter walk, but only the seen side is known to be floor
    goal = select_standoff(grid, np.array([4.2, 0.5]), target, Z1Kinematics(), GridPlanner(GridCosts(0.3, 0.5)))
    assert goal is not None and goal.x < 2.8


def test_a_standoff_behind_an_unseen_wall_is_refused_even_when_nothing_else_is_free() -> None:
    """The arm's IK would reach the sideboard's top from behind the unseen wall; the robot never could."""
    occ = np.zeros((100, 100), bool)
    occ[40:64, 56:65] = True  # the sideboard, x = 2.8 .. 3.25
    known = np.zeros((100, 100), bool)
    known[:, :66] = True
    lethal_front = np.zeros((100, 100), bool)
    lethal_front[:, 30:56] = True  # someone stands all along the seen side: no pose there is free
    cost = np.where((ndimage.distance_transform_edt(~occ) * RES <= 0.3) | lethal_front, np.inf, 0.0).astype(np.float32)
    grid = SemanticGrid(0.0, 0.0, RES, occ, known, np.zeros((100, 100, 0), np.float32), cost)
    goal = select_standoff(
        grid, np.array([4.2, 0.5]), np.array([3.02, 2.6, 0.85]), Z1Kinematics(), GridPlanner(GridCosts(0.3, 0.5))
    )
    assert goal is None


def test_sees_target_follows_the_segment_to_the_first_occupied_cell() -> None:
    from motion.base_goal import sees_target

    occ = np.zeros((60, 60), bool)
    occ[20:40, 40:50] = True  # a table, x = 2.0 .. 2.5
    known = np.zeros((60, 60), bool)
    known[:, 10:40] = True  # seen from x = 0.5 up to the table's front edge
    grid = SemanticGrid(0.0, 0.0, RES, occ, known, np.zeros((60, 60, 0), np.float32), np.zeros((60, 60), np.float32))
    target = np.array([2.2, 1.5, 0.7])
    assert sees_target(grid, 1.2, 1.5, target)  # in front: seen floor, then the table
    assert sees_target(grid, 0.3, 1.5, target)  # the unseen first 0.5 m under the robot do not count
    assert not sees_target(grid, 2.2, 2.9, target)  # from the side nobody has looked at


def _sideboard_grid() -> SemanticGrid:
    occ = np.zeros((100, 100), bool)
    occ[40:64, 56:65] = True  # the sideboard, x = 2.8 .. 3.25
    known = np.ones((100, 100), bool)
    cost = np.where(ndimage.distance_transform_edt(~occ) * RES <= 0.3, np.inf, 0.0).astype(np.float32)
    return SemanticGrid(0.0, 0.0, RES, occ, known, np.zeros((100, 100, 0), np.float32), cost)


def test_a_standoff_the_costlier_check_refuses_gives_way_to_the_next_best_one() -> None:
    """`accept` (the grasp's full pose and arm plan, in the planners) has the last word: the
    pose position-and-approach IK liked best is skipped when it refuses it."""
    grid, target, kin = _sideboard_grid(), np.array([3.02, 2.6, 0.85]), Z1Kinematics()
    best = select_standoff(grid, np.array([1.0, 2.6]), target, kin, GridPlanner(GridCosts(0.3, 0.5)))
    assert best is not None
    asked: list[tuple[float, float]] = []

    def accept(T_map_base: np.ndarray) -> bool:
        asked.append((float(T_map_base[0, 3]), float(T_map_base[1, 3])))
        return len(asked) > 1  # refuse the first pose asked about

    goal = select_standoff(grid, np.array([1.0, 2.6]), target, kin, GridPlanner(GridCosts(0.3, 0.5)), accept=accept)
    assert goal is not None and asked[0] == (best.x, best.y) and (goal.x, goal.y) == asked[1] and goal.accepted
    # the next pose asked about is another spot or heading, not the refused one's neighbour
    d_yaw = abs(np.arctan2(np.sin(goal.yaw - best.yaw), np.cos(goal.yaw - best.yaw)))
    assert np.hypot(goal.x - best.x, goal.y - best.y) >= ACCEPT_SEPARATION[0] or d_yaw >= ACCEPT_SEPARATION[1]


def test_a_standoff_search_asks_the_costlier_check_at_most_max_accepts_times_then_gives_the_best_pose() -> None:
    """A refusal orders the poses, it does not forbid them: the check is made with the arm
    folded and the object as seen from afar; a grasp planned again once there may reach."""
    grid, target, kin = _sideboard_grid(), np.array([3.02, 2.6, 0.85]), Z1Kinematics()
    asked: list[int] = []

    def never(T_map_base: np.ndarray) -> bool:
        asked.append(1)
        return False

    planner = GridPlanner(GridCosts(0.3, 0.5))
    best = select_standoff(grid, np.array([1.0, 2.6]), target, kin, planner)
    goal = select_standoff(grid, np.array([1.0, 2.6]), target, kin, planner, accept=never, max_accepts=3)
    assert len(asked) == 3
    assert best is not None and goal is not None and (goal.x, goal.y) == (best.x, best.y)
    assert goal.accepted is False and best.accepted is None


def test_a_sideways_approach_with_a_window_is_served_only_from_behind_it() -> None:
    """`approach_window`: the gripper travels away from the base, so a pose whose heading is
    more than the window off the approach's azimuth is never chosen."""
    from motion.grasp import side_approach

    grid, target, kin = _sideboard_grid(), np.array([3.02, 2.15, 0.85]), Z1Kinematics()  # by its south end
    approach = side_approach(np.pi / 2, 0.8)  # travelling north, pitched down
    goal = select_standoff(
        grid,
        np.array([1.0, 2.6]),
        target,
        kin,
        GridPlanner(GridCosts(0.3, 0.5)),
        approach=approach,
        approach_window=0.6,
    )
    assert goal is not None
    assert abs(np.arctan2(np.sin(goal.yaw - np.pi / 2), np.cos(goal.yaw - np.pi / 2))) <= 0.6
    assert goal.y < target[1]  # south of the target, facing north


@given(st.floats(-10.0, 10.0), st.floats(0.0, 1.5))
def test_a_side_approach_is_a_unit_vector_along_its_azimuth_pitched_down_by_its_tilt(
    azimuth: float, tilt: float
) -> None:
    from motion.grasp import azimuth_of, side_approach

    a = side_approach(azimuth, tilt)
    assert np.linalg.norm(a) == pytest.approx(1.0)
    assert np.arcsin(-a[2]) == pytest.approx(tilt, abs=1e-9)
    if tilt < 1.5:
        assert np.cos(azimuth_of(a) - azimuth) == pytest.approx(1.0)
