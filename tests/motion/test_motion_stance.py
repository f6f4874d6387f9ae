"""The stance: the body height the arm works from, and the reach it buys."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers import b1_model
from drivers.transforms import se2
from motion.base_goal import B1_STAND_HEIGHT, select_standoff
from motion.grid_planner import GridCosts, GridPlanner
from motion.ik import IKOptions, reach
from motion.stance import BODY_HEIGHT_RANGE, base_height_for, body_height_for
from motion.z1_kinematics import Z1Kinematics
from perception.types import SemanticGrid

DOWN = np.array([0.0, 0.0, -1.0])


@given(st.floats(-1.0, 3.0), st.floats(-1.0, 3.0))
def test_the_stance_stays_in_the_b1_range_and_rises_with_the_work_height(z1: float, z2: float) -> None:
    lo, hi = sorted((z1, z2))
    assert BODY_HEIGHT_RANGE[0] <= body_height_for(lo) <= body_height_for(hi) <= BODY_HEIGHT_RANGE[1]
    assert base_height_for(lo) == pytest.approx(b1_model.STAND_HEIGHT + body_height_for(lo))


@pytest.mark.parametrize(
    "z, ahead",
    [
        (0.95, 0.66),  # a bar-height counter: no top-down approach at all from the nominal stand
        (0.87, 0.72),  # a high table top: standing, the wrist's pitch limit ends the reach at 0.60 m
        (0.35, 0.72),  # a low coffee table: the arm cannot bend that far down from the nominal stand
    ],
)
def test_a_top_down_approach_out_of_reach_standing_is_reached_in_its_stance(z: float, ahead: float) -> None:
    kin, point = Z1Kinematics(), np.array([ahead, 0.0, z])
    options = IKOptions(max_seeds=8)
    assert not reach(kin, se2(0, 0, 0, z=B1_STAND_HEIGHT), point, DOWN, options=options).success
    assert reach(kin, se2(0, 0, 0, z=base_height_for(z)), point, DOWN, options=options).success


def _table_grid() -> SemanticGrid:
    occupancy = np.zeros((80, 80), bool)
    occupancy[38:43, 38:43] = True  # a 0.5 m table at (4.05, 4.05)
    return SemanticGrid(
        origin_x=0.0,
        origin_y=0.0,
        resolution=0.1,
        occupancy=occupancy,
        known=np.ones((80, 80), bool),
        features=np.zeros((80, 80, 1), np.float32),
        cost=np.zeros((80, 80), np.float32),
    )


def test_a_standoff_for_a_high_top_is_found_in_its_stance_and_records_it() -> None:
    grid, kin = _table_grid(), Z1Kinematics()
    target = np.array([4.25, 4.05, 0.97])  # by the edge facing the robot
    planner = GridPlanner(GridCosts(0.3, 0.5))
    standing = select_standoff(grid, np.array([7.0, 4.0]), target, kin, planner, approach=DOWN, base_height=0.58)
    assert standing is None  # the nominal stand reaches no top-down grasp at 0.97 m from anywhere
    goal = select_standoff(grid, np.array([7.0, 4.0]), target, kin, planner, approach=DOWN)
    assert goal is not None and goal.body_height == pytest.approx(0.16)
    T = goal.T_map_base() @ kin.T_base_arm @ kin.fk(goal.ik.q)
    np.testing.assert_allclose(T[:3, 3], target, atol=1e-3)  # the IK holds at the recorded stance
    assert goal.T_map_base()[2, 3] == pytest.approx(B1_STAND_HEIGHT + 0.16)


def test_an_object_is_worked_at_in_the_stance_of_a_point_above_it_where_the_pregrasp_is() -> None:
    from motion.stance import OBJECT_WORK_RISE, object_body_height

    # a marker on a 0.74 m meeting table: its pre-grasp 0.87 m high was out of reach at the
    # stance for the marker's own centroid (+0.08 m)
    assert body_height_for(0.75) == 0.08 and object_body_height(0.75) == 0.16
    assert object_body_height(0.3) == body_height_for(0.3 + OBJECT_WORK_RISE)
