"""The planning façade (motion/planners.py): refusals with reasons, never a silent change of goal."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from drivers.z1_model import ARM_LOWER
from motion.planners import MotionPlanners, PlanningError, joint_range_error
from motion.z1_kinematics import DEFAULT_T_BASE_ARM


class _NoScene:
    def distance(self, points):  # nothing near the arm
        return np.full(len(np.asarray(points).reshape(-1, 3)), np.inf)


class _Config:
    arm_plan_budget = 1.0
    lift_height = 0.12


def test_a_joint_goal_out_of_range_is_refused_with_the_joint_value_and_limit_not_clipped() -> None:
    planners = MotionPlanners(DEFAULT_T_BASE_ARM, _NoScene(), _Config())
    goal = np.zeros(6)
    goal[0] = ARM_LOWER[0] - 0.3
    with pytest.raises(PlanningError, match=rf"joint1 = {goal[0]:.3f} rad is below its lower limit {ARM_LOWER[0]:.3f}"):
        planners.arm_to_joints(np.eye(4), np.zeros(6), goal, threading.Event())


@pytest.mark.parametrize("k", range(6))
def test_joint_range_error_names_each_joint(k: int) -> None:
    q = np.zeros(6)
    q[k] = 10.0
    assert joint_range_error(q).startswith(f"joint goal out of range: joint{k + 1} = 10.000 rad is above")
    q[k] = float("nan")
    assert joint_range_error(q) == f"joint goal joint{k + 1} = nan is not a number"
