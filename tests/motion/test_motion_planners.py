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


def test_a_receptacle_seen_from_outside_the_mapped_area_still_gets_a_pose_facing_it() -> None:
    """The head camera does not see the floor within about 1 m of the body, so at the start the
    robot stands outside its own grid; a low cart seen 3 m off, which no standoff reaches, must
    still get a free pose facing it (NavigateTo goes there), not "no free standoff pose"."""
    from scipy import ndimage

    from perception.types import Cluster, SemanticGrid

    res, H, W = 0.05, 60, 100  # x 2.0 .. 7.0, y 0 .. 3.0: mapped; the robot at x 1.1, off the grid
    occ = np.zeros((H, W), bool)
    occ[10:22, 40:50] = True  # the cart, x 4.0 .. 4.5, y 0.5 .. 1.1
    known = np.ones((H, W), bool)
    cost = np.where(ndimage.distance_transform_edt(~occ) * res <= 0.3, np.inf, 0.0).astype(np.float32)
    grid = SemanticGrid(2.0, 0.0, res, occ, known, np.zeros((H, W, 0), np.float32), cost)
    lo, hi = np.array([4.0, 0.5, 0.05]), np.array([4.5, 1.1, 0.2])  # only its lower shelf seen: no IK reaches
    pts = np.random.default_rng(0).uniform(lo, hi, (50, 3))
    cart = Cluster((lo + hi) / 2, hi - lo, lo, hi, 50, 0.9, "cart", pts)
    planners = MotionPlanners(DEFAULT_T_BASE_ARM, _NoScene(), _Config())
    goal = planners.standoff_pose(grid, cart, (1.1, 2.5), 0.7, threading.Event())
    assert goal is not None
    assert np.hypot(goal.x - cart.centroid[0], goal.y - cart.centroid[1]) <= 1.2 + 0.3  # close enough to arrive
    i, j = grid.cell_of(goal.x, goal.y)
    assert np.isfinite(cost[i, j])


def _cluster(points: np.ndarray):
    from perception.types import Cluster

    lo, hi = points.min(axis=0), points.max(axis=0)
    return Cluster((lo + hi) / 2, hi - lo, lo, hi, len(points), 0.9, "spanner", points)


def _spanner_on_a_cart(rng: np.random.Generator) -> np.ndarray:
    """Points of a spanner lying in the middle of a 0.83 m high cart at (4.25, 1.5), its 20 mm
    grip along y (across the view of a robot to the east), its 50 mm jaw end at +y."""
    top = 0.83
    s, a = rng.uniform(-0.06, 0.06, 600), rng.uniform(0.0, 2 * np.pi, 600)
    grip = np.column_stack([4.25 + 0.01 * np.cos(a), 1.5 + s, top + 0.01 + 0.01 * np.sin(a)])
    head = rng.uniform([4.225, 1.56, top + 0.005], [4.275, 1.585, top + 0.015], (200, 3))
    return np.vstack([grip, head])


def test_a_tool_out_of_reach_from_the_robots_side_gets_a_standoff_from_another_side(monkeypatch) -> None:
    """From the robot's side the jaws fit the grip only with a jaw below the cart's top (side
    approaches) or reach it from no pose there (top-down, steep), since the tool lies in the
    middle of a high cart: the standoff search goes round the part to a pose from which the
    arm plans the grasp."""
    from scipy import ndimage

    import motion.planners as planners_module
    from motion.grasp import SIDE_TILTS, GraspError, plan_grasp, side_approach
    from perception.types import SemanticGrid

    res, H, W = 0.05, 80, 100  # x 2 .. 7, y -0.5 .. 3.5
    occ = np.zeros((H, W), bool)
    occ[35:45, 40:50] = True  # the cart, x 4.0 .. 4.5, y 1.25 .. 1.75
    known = np.ones((H, W), bool)
    cost = np.where(ndimage.distance_transform_edt(~occ) * res <= 0.3, np.inf, 0.0).astype(np.float32)
    grid = SemanticGrid(2.0, -0.5, res, occ, known, np.zeros((H, W, 0), np.float32), cost)
    tool = _spanner_on_a_cart(np.random.default_rng(0))
    robot_xy = (5.6, 1.5)  # east of the cart, looking west across the grip
    for tilt in SIDE_TILTS:
        with pytest.raises(GraspError, match="below the surface"):
            plan_grasp(tool, tool, approach=side_approach(np.pi, tilt))
    planners = MotionPlanners(DEFAULT_T_BASE_ARM, _NoScene(), _Config())
    cancel = threading.Event()
    down = planners.grasp_plan(_cluster(tool), _cluster(tool), np.eye(4), np.zeros(6), cancel, np.array([0, 0, -1.0]))
    goal = planners.grasp_standoff(grid, down, robot_xy, 0.7, cancel)
    assert goal is not None and goal.approach is not None and goal.accepted
    off = abs(np.arctan2(goal.approach[1], goal.approach[0]) - np.pi)
    assert min(off, 2 * np.pi - off) >= np.pi / 4 - 0.05  # not from the robot's side (motion refines it)
    plan = plan_grasp(tool, tool, approach=goal.approach, lift_height=0.12)
    assert planners.grasp_reachable(goal.T_map_base(), np.zeros(6), plan, cancel) is None
    monkeypatch.setattr(planners_module, "STANDOFF_AZIMUTHS", ())
    only_this_side = planners.grasp_standoff(grid, down, robot_xy, 0.7, cancel)
    assert only_this_side is None or only_this_side.accepted is False
