"""Standoff goal selection: where the base stands to work at a receptacle."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from motion.base_goal import select_standoff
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
