"""`MotionPlanners`: the skills' `Planners` implemented with the project's `motion/` layer.

Arm: IK (motion.ik) for the goal, OMPL (motion.arm_planner.ArmPlanner, RRTConnect) against the
perception service's distance field, ruckig time parameterisation (motion.trajectory), all in
the arm frame computed from the base pose at planning time. Straight-line gripper moves (the
push, the lift, backing off) are IK along interpolated poses, each seeded by the last, checked
against limits and self-collision only: the push is meant to touch the object.

Base: motion's path follower (affordance-aware search on the grid + pure pursuit, replanning on
each new grid), standoff goal selection (`motion.base_goal`) and frontier exploration
(`motion.exploration`). Grasps: `motion.grasp.plan_grasp` and `linear_joint_path`.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drivers.messages import JointTrajectory
from perception.types import Cluster, PerceptionService, SemanticGrid
from skills.base import SkillFailure
from skills.planning import BaseGoal, GraspPlan
from skills.worker import check_cancelled


def look_at_pose(
    T_map_base: NDArray[np.float64], point: NDArray[np.float64], distance: float, elevation: float, azimuth: float
) -> NDArray[np.float64]:
    """A `map` gripper pose `distance` m from `point`, its x (approach) axis pointing at it from
    `elevation` rad above the horizontal, `azimuth` rad around the vertical from the robot's side."""
    base_xy = T_map_base[:2, 3]
    d = np.asarray(point[:2], dtype=np.float64) - base_xy
    heading = float(np.arctan2(d[1], d[0])) + azimuth
    view = np.array([np.cos(elevation) * np.cos(heading), np.cos(elevation) * np.sin(heading), -np.sin(elevation)])
    x = view / np.linalg.norm(view)
    y = np.cross([0.0, 0.0, 1.0], x)
    y = y / (np.linalg.norm(y) or 1.0)
    z = np.cross(x, y)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = np.asarray(point, dtype=np.float64) - distance * x
    return T


STANDOFF_TILTS = (0.8, 0.5)
"""Approach pitches (rad below horizontal) tried for a grasp standoff when the plan's own approach
is achievable from no base pose (the pitches skills.part_query plans with from the robot's side)."""


class MotionPlanners:
    """Planners backed by motion/. One instance per run; safe for one plan at a time."""

    def __init__(self, T_base_arm: NDArray[np.float64], perception: PerceptionService, config: Any) -> None:
        from motion.arm_planner import ArmPlanner
        from motion.z1_kinematics import Z1Kinematics

        self.kinematics = Z1Kinematics(T_base_arm=np.asarray(T_base_arm, dtype=np.float64))
        self.arm = ArmPlanner(kinematics=self.kinematics)
        self.perception = perception
        self.config = config
        self._lock = threading.Lock()
        self._grasp_points: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    # -- arm ------------------------------------------------------------------------------------

    def _scene(self, T_map_base: NDArray[np.float64]) -> None:
        from motion.collision import CollisionScene

        self.arm.set_scene(CollisionScene(distance=self.perception.distance), T_map_base @ self.kinematics.T_base_arm)

    def _start(self, q0) -> NDArray[np.float64]:
        """The measured joints, nudged onto the limits they rest against (a joint at its hard
        stop reads a hair outside it, which the planner would call an invalid start)."""
        q = np.asarray(q0, dtype=np.float64)
        lo, hi = self.kinematics.lower, self.kinematics.upper
        if np.all(q >= lo - 0.02) and np.all(q <= hi + 0.02):
            return np.clip(q, lo, hi)
        return q

    def _timed(self, path: NDArray[np.float64], gripper: float | None) -> JointTrajectory:
        from motion.trajectory import time_parameterize

        return time_parameterize(path, gripper=gripper)

    def arm_to_pose(self, T_map_base, q0, T_map_target, gripper, cancel) -> JointTrajectory | None:
        q0 = self._start(q0)
        from motion.ik import solve_pose

        with self._lock:
            self._scene(T_map_base)
            T_arm = self.kinematics.T_arm_target(T_map_base, T_map_target)
            ik = solve_pose(self.kinematics, T_arm, q0, is_valid=self.arm.is_valid)
            if not ik.success or ik.q is None:
                raise SkillFailure(f"no IK for the gripper at {np.round(T_map_target[:3, 3], 2).tolist()}: {ik.reason}")
            check_cancelled(cancel, "arm planning")
        plan = self.arm.plan(q0, ik.q, self.config.arm_plan_budget, cancel)
        check_cancelled(cancel, "arm planning")
        if not plan.solved:
            raise SkillFailure(f"no arm plan: {plan.status} {plan.detail}".strip())
        return self._timed(plan.path, gripper)

    def arm_to_joints(self, T_map_base, q0, q_goal, cancel) -> JointTrajectory:
        q0 = self._start(q0)
        goal = np.clip(np.asarray(q_goal, dtype=np.float64), self.kinematics.lower, self.kinematics.upper)
        with self._lock:
            self._scene(T_map_base)
        plan = self.arm.plan(q0, goal, self.config.arm_plan_budget, cancel)
        check_cancelled(cancel, "arm planning")
        if not plan.solved:
            raise SkillFailure(f"no arm plan to the joint goal: {plan.status} {plan.detail}".strip())
        return self._timed(plan.path, None)

    def arm_look_at(self, T_map_base, q0, point, distance, elevation, azimuth, cancel) -> JointTrajectory | None:
        T = look_at_pose(T_map_base, point, distance, elevation, azimuth)
        return self._point(T_map_base, q0, T[:3, 3], T[:3, 0], cancel)

    def arm_point_camera(self, T_map_base, q0, position, point, cancel) -> JointTrajectory | None:
        direction = np.asarray(point, dtype=np.float64) - np.asarray(position, dtype=np.float64)
        return self._point(
            T_map_base, q0, np.asarray(position, dtype=np.float64), direction / np.linalg.norm(direction), cancel
        )

    def _point(self, T_map_base, q0, p_map, approach_map, cancel) -> JointTrajectory | None:
        """Plan to the gripper at `p_map` with its approach (x) axis along `approach_map`."""
        q0 = self._start(q0)
        T_map_arm = T_map_base @ self.kinematics.T_base_arm
        R_arm_map = T_map_arm[:3, :3].T
        p_arm = R_arm_map @ (p_map - T_map_arm[:3, 3])
        with self._lock:
            self._scene(T_map_base)
        plan, ik = self.arm.plan_to_position(q0, p_arm, R_arm_map @ approach_map, self.config.arm_plan_budget, cancel)
        check_cancelled(cancel, "arm planning")
        if not plan.solved:
            raise SkillFailure(
                f"no arm plan to ({p_map[0]:.2f}, {p_map[1]:.2f}, {p_map[2]:.2f}): {plan.status} {plan.detail or ik.reason}".strip()
            )
        return self._timed(plan.path, None)

    def arm_line(self, T_map_base, q0, T_map_target, gripper, cancel) -> JointTrajectory | None:
        q0 = self._start(q0)
        from motion.grasp import linear_joint_path

        check_cancelled(cancel, "arm line")
        with self._lock:
            path = linear_joint_path(self.kinematics, q0, self.kinematics.T_arm_target(T_map_base, T_map_target))
        if path is None:
            raise SkillFailure(f"no straight gripper path to {np.round(T_map_target[:3, 3], 3).tolist()}")
        return self._timed(path, gripper)

    def grasp_plan(self, part: Cluster, obj: Cluster, T_map_base, q0, cancel, approach=None) -> GraspPlan | None:
        from motion.grasp import GraspError, plan_grasp

        self._grasp_points = (np.asarray(part.points, dtype=np.float64), np.asarray(obj.points, dtype=np.float64))
        try:
            plan = plan_grasp(
                part.points,
                obj.points,
                from_xy=T_map_base[:2, 3],
                approach=approach,
                lift_height=self.config.lift_height,
            )
        except GraspError as error:
            raise SkillFailure(str(error)) from error
        result = GraspPlan(
            T_map_pregrasp=plan.T_map_pregrasp,
            T_map_grasp=plan.T_map_grasp,
            T_map_lift=plan.T_map_lift,
            approach=plan.approach,
            push=plan.push_distance,
            lift=self.config.lift_height,
            gripper_open=plan.gripper_open,
            gripper_close=plan.gripper_close,
            detail=plan,
        )
        check_cancelled(cancel, "grasp planning")
        return result

    def grasp_reachable(self, T_map_base, q0, plan: GraspPlan, cancel) -> str | None:
        """None if the pre-grasp can be planned to and the push from there is a straight line
        the arm can follow (what the grasp will run); else why not."""
        try:
            trajectory = self.arm_to_pose(T_map_base, q0, plan.T_map_pregrasp, plan.gripper_open, cancel)
        except SkillFailure as error:
            return str(error)
        from motion.grasp import linear_joint_path

        q_pre = np.asarray(trajectory.q[-1], dtype=np.float64) if trajectory is not None else self._start(q0)
        with self._lock:
            push = linear_joint_path(self.kinematics, q_pre, self.kinematics.T_arm_target(T_map_base, plan.T_map_grasp))
        return None if push is not None else "no straight push from the pre-grasp to the grasp pose"

    def grasp_standoff(self, grid: SemanticGrid, plan: GraspPlan, robot_xy, standoff: float, cancel) -> BaseGoal | None:
        """A base pose achieving the plan's approach at its grasp point; failing that (a top-down
        grasp beyond the arm's reach from anywhere beside a desk), one achieving the same part's
        grasp pitched down `STANDOFF_TILTS` rad from the robot's side, as the grasp is planned
        again once the base is there."""
        from motion.grasp import GraspError, plan_grasp

        goal = self._standoff_for(grid, plan.T_map_grasp, plan.approach, robot_xy, standoff)
        if goal is not None or self._grasp_points is None:
            return goal
        part, obj = self._grasp_points
        toward = part.mean(axis=0)[:2] - np.asarray(robot_xy, dtype=np.float64)
        toward = toward / (np.linalg.norm(toward) or 1.0)
        for tilt in STANDOFF_TILTS:
            approach = np.array([toward[0] * np.cos(tilt), toward[1] * np.cos(tilt), -np.sin(tilt)])
            try:
                alt = plan_grasp(part, obj, approach=approach, lift_height=self.config.lift_height)
            except GraspError:
                continue
            if cancel is not None:
                check_cancelled(cancel, "grasp standoff")
            goal = self._standoff_for(grid, alt.T_map_grasp, alt.approach, robot_xy, standoff)
            if goal is not None:
                return goal
        return None

    def _standoff_for(self, grid: SemanticGrid, T_map_grasp, approach, robot_xy, standoff: float) -> BaseGoal | None:
        from motion.base_goal import select_standoff

        target = np.asarray(T_map_grasp[:3, 3], dtype=np.float64)
        rings = tuple(r for r in (standoff - 0.1, standoff, standoff + 0.1, standoff + 0.2, standoff + 0.3) if r > 0.3)
        goal = select_standoff(
            grid,
            np.asarray(robot_xy),
            target,
            self.kinematics,
            standoffs=rings,
            preferred=standoff,
            approach=np.asarray(approach, dtype=np.float64),
        )
        return None if goal is None else BaseGoal(goal.x, goal.y, goal.yaw, target)

    # -- base -----------------------------------------------------------------------------------

    def follower(self, goal_xy, goal_yaw):
        from motion.path_follower import PathFollower

        return _Follower(PathFollower(), goal_xy, goal_yaw)

    def standoff_pose(self, grid: SemanticGrid, cluster: Cluster, robot_xy, standoff: float, cancel) -> BaseGoal | None:
        from motion.base_goal import select_standoff

        target = reach_targets(cluster, robot_xy)
        # Nearer rings first: position-only IK still "reaches" from the far rings with the arm
        # stretched out, where no grasp orientation fits, and the path term would pick them for
        # being a few decimetres shorter to walk. Farther rings only when no near one is free.
        for rings in ((standoff - 0.1, standoff), (standoff + 0.1, standoff + 0.2, standoff + 0.3)):
            rings = tuple(r for r in rings if r > 0.3)
            goal = select_standoff(
                grid, np.asarray(robot_xy), target, self.kinematics, standoffs=rings, preferred=standoff
            )
            if goal is not None:
                served = target[0] if goal.target is None else goal.target
                return BaseGoal(goal.x, goal.y, goal.yaw, np.asarray(served, dtype=np.float64))
        target = target[0]
        # nowhere the arm reaches it from (a car's trunk, a tall shelf): still go and face it,
        # from the cheapest free cell on wider rings; the arm skills that follow will say so
        return self._facing_pose(grid, robot_xy, target, [standoff + 0.1 * k for k in range(2, 16)])

    def _facing_pose(self, grid: SemanticGrid, robot_xy, target, radii) -> BaseGoal | None:
        from motion.grid_planner import GridPlanner

        planner = GridPlanner()
        cost = planner.cost_map(grid)
        try:
            search = planner.search_from(grid, np.asarray(robot_xy, dtype=np.float64), cost)
        except ValueError:
            return None
        if search is None:
            return None
        H, W = grid.shape
        best = None
        for r in radii:
            for theta in np.linspace(0.0, 2 * np.pi, 36, endpoint=False):
                x, y = target[0] + r * np.cos(theta), target[1] + r * np.sin(theta)
                i, j = grid.cell_of(float(x), float(y))
                if 0 <= i < H and 0 <= j < W and np.isfinite(cost[i, j]) and search.reachable((i, j)):
                    score = float(search.distance[i, j]) + 2.0 * r
                    if best is None or score < best[0]:
                        best = (score, float(x), float(y))
            if best is not None:
                break
        if best is None:
            return None
        _, x, y = best
        return BaseGoal(
            x,
            y,
            float(np.arctan2(target[1] - y, target[0] - x)),
            np.asarray(target, dtype=np.float64),
            within_reach=False,
        )

    def reachable(self, T_map_base, point) -> bool:
        from motion.ik import IKOptions, reach

        with self._lock:
            return bool(
                reach(
                    self.kinematics, T_map_base, np.asarray(point, dtype=np.float64), options=IKOptions(max_seeds=4)
                ).success
            )

    def next_frontier(self, grid: SemanticGrid, robot_xy, exclude, cancel):
        from motion.exploration import next_frontier

        goal = next_frontier(grid, np.asarray(robot_xy), exclude=list(exclude))
        return None if goal is None else (goal.x, goal.y, goal.yaw)


#: Heights (m, map z) of surface points the Z1 on a standing B1 can work at.
WORK_HEIGHTS = (0.15, 1.15)


def surface_points(
    cluster: Cluster, column: float = 0.05, heights: tuple[float, float] = WORK_HEIGHTS
) -> NDArray[np.float64]:
    """The cluster's upward surfaces the arm could work on: the highest point of each `column` m
    xy column, kept where that is within `heights`. A car's cabin roof is too high, so of a car
    only the trunk (and bonnet) remain; the sides of a body never are a column's top."""
    pts = np.asarray(cluster.points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return pts
    cols = np.floor(pts[:, :2] / column).astype(np.int64)
    order = np.lexsort((-pts[:, 2], cols[:, 1], cols[:, 0]))
    cols_sorted = cols[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(cols_sorted[1:] != cols_sorted[:-1], axis=1)
    tops = pts[order[first]]
    return tops[(tops[:, 2] >= heights[0]) & (tops[:, 2] <= heights[1])]


def reach_targets(cluster: Cluster, robot_xy) -> NDArray[np.float64]:
    """(N, 3) points the arm may work at, the preferred first (`reach_point`): the preferred one
    on the near edge of the workable surfaces, then the other surface points (motion's standoff
    selection charges each its distance from the first)."""
    tops = surface_points(cluster)
    if len(tops) == 0:
        return reach_point(cluster, robot_xy).reshape(1, 3)
    first = _near_edge(tops, np.asarray(cluster.centroid, dtype=np.float64), robot_xy)
    return np.vstack([first, tops])


def _near_edge(top: NDArray[np.float64], centroid: NDArray[np.float64], robot_xy) -> NDArray[np.float64]:
    """The median of the `top` points nearest the robot, pulled 0.15 m towards the centroid."""
    d = np.linalg.norm(top[:, :2] - np.asarray(robot_xy), axis=1)
    near = top[d <= np.quantile(d, 0.1)]
    p = np.median(near, axis=0)
    inward = np.mean(top[:, :2], axis=0) - p[:2]
    n = np.linalg.norm(inward)
    if n > 1e-6:
        p[:2] += inward / n * min(0.15, n)
    return p


def reach_point(cluster: Cluster, robot_xy) -> NDArray[np.float64]:
    """The point of a receptacle the arm should reach: on its top surface, at the median of the
    top points nearest the robot (a table's near edge region), pulled 0.15 m inwards."""
    pts = np.asarray(cluster.points, dtype=np.float64)
    top = pts[pts[:, 2] >= cluster.upper[2] - 0.05]
    if len(top) == 0:
        return np.asarray(cluster.centroid, dtype=np.float64)
    d = np.linalg.norm(top[:, :2] - np.asarray(robot_xy), axis=1)
    near = top[d <= np.quantile(d, 0.1)]
    p = np.median(near, axis=0)
    inward = cluster.centroid[:2] - p[:2]
    n = np.linalg.norm(inward)
    if n > 1e-6:
        p[:2] += inward / n * min(0.15, n)
    return p


class _Follower:
    """motion.path_follower.PathFollower as the skills' `Follower`."""

    def __init__(self, follower, goal_xy, goal_yaw) -> None:
        self._f = follower
        self._f.set_goal(float(goal_xy[0]), float(goal_xy[1]), goal_yaw)

    @property
    def path(self):
        return self._f.path

    def update(self, grid, pose):
        cmd = self._f.update(grid, pose)
        return cmd.vx, cmd.vy, cmd.wz, cmd.status, cmd.replanned
