"""`MotionPlanners`: the skills' `Planners` implemented with the project's `motion/` layer.

Arm: IK (motion.ik) for the goal, OMPL (motion.arm_planner.ArmPlanner, RRTConnect) against the
perception service's distance field, ruckig time parameterisation (motion.trajectory), all in
the arm frame computed from the base pose at planning time. Straight-line gripper moves (the
push, the lift, backing off) are IK along interpolated poses, each seeded by the last, checked
against limits and self-collision only: the push is meant to touch the object.

Base: affordance-aware A*, standoff goal selection, path following and frontier exploration
from motion (their modules are named where used).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drivers.messages import JointTrajectory
from perception.types import Cluster, PerceptionService, SemanticGrid
from skills.base import SkillFailure
from skills.planning import GraspPlan
from skills.worker import check_cancelled


def look_at_pose(T_map_base: NDArray[np.float64], point: NDArray[np.float64], distance: float, elevation: float, azimuth: float) -> NDArray[np.float64]:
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

    # -- arm ------------------------------------------------------------------------------------

    def _scene(self, T_map_base: NDArray[np.float64]) -> None:
        from motion.collision import CollisionScene

        self.arm.set_scene(CollisionScene(distance=self.perception.distance), T_map_base @ self.kinematics.T_base_arm)

    def _timed(self, path: NDArray[np.float64], gripper: float | None) -> JointTrajectory:
        from motion.trajectory import time_parameterize

        return time_parameterize(path, gripper=gripper)

    def arm_to_pose(self, T_map_base, q0, T_map_target, gripper, cancel) -> JointTrajectory | None:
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

    def arm_look_at(self, T_map_base, q0, point, distance, elevation, azimuth, cancel) -> JointTrajectory | None:
        T = look_at_pose(T_map_base, point, distance, elevation, azimuth)
        return self._point(T_map_base, q0, T[:3, 3], T[:3, 0], cancel)

    def arm_point_camera(self, T_map_base, q0, position, point, cancel) -> JointTrajectory | None:
        direction = np.asarray(point, dtype=np.float64) - np.asarray(position, dtype=np.float64)
        return self._point(T_map_base, q0, np.asarray(position, dtype=np.float64), direction / np.linalg.norm(direction), cancel)

    def _point(self, T_map_base, q0, p_map, approach_map, cancel) -> JointTrajectory | None:
        """Plan to the gripper at `p_map` with its approach (x) axis along `approach_map`."""
        T_map_arm = T_map_base @ self.kinematics.T_base_arm
        R_arm_map = T_map_arm[:3, :3].T
        p_arm = R_arm_map @ (p_map - T_map_arm[:3, 3])
        with self._lock:
            self._scene(T_map_base)
        plan, ik = self.arm.plan_to_position(q0, p_arm, R_arm_map @ approach_map, self.config.arm_plan_budget, cancel)
        check_cancelled(cancel, "arm planning")
        if not plan.solved:
            raise SkillFailure(f"no arm plan to ({p_map[0]:.2f}, {p_map[1]:.2f}, {p_map[2]:.2f}): {plan.status} {plan.detail or ik.reason}".strip())
        return self._timed(plan.path, None)

    def arm_line(self, T_map_base, q0, T_map_target, gripper, cancel, step: float = 0.01) -> JointTrajectory | None:
        from motion.ik import IKOptions, solve_pose

        start = self.kinematics.fk(q0)
        goal = self.kinematics.T_arm_target(T_map_base, T_map_target)
        n = max(2, int(np.ceil(np.linalg.norm(goal[:3, 3] - start[:3, 3]) / step)) + 1)
        options = IKOptions(max_seeds=1)
        path = [np.asarray(q0, dtype=np.float64)]
        with self._lock:
            for s in np.linspace(0.0, 1.0, n)[1:]:
                check_cancelled(cancel, "arm line")
                T = start.copy()
                T[:3, 3] = start[:3, 3] + s * (goal[:3, 3] - start[:3, 3])
                T[:3, :3] = goal[:3, :3] if s == 1.0 else start[:3, :3]
                ik = solve_pose(self.kinematics, T, path[-1], options, is_valid=lambda q: not self.arm.collision.self_collision(q))
                if not ik.success or ik.q is None or np.max(np.abs(ik.q - path[-1])) > 0.3:
                    return None
                path.append(ik.q)
        return self._timed(np.asarray(path), gripper)

    def grasp_plan(self, part: Cluster, obj: Cluster, T_map_base, q0, cancel) -> GraspPlan | None:
        from motion import grasp as grasp_geometry

        plan = grasp_geometry.open_push_close(part.points, obj.points, T_map_base, lift=self.config.lift_height)
        if plan is None:
            return None
        result = GraspPlan(
            T_map_pregrasp=plan.T_map_pregrasp,
            T_map_grasp=plan.T_map_grasp,
            T_map_lift=plan.T_map_lift,
            approach=plan.approach,
            push=plan.push,
            lift=plan.lift,
            detail=plan,
        )
        check_cancelled(cancel, "grasp planning")
        if self.arm_to_pose(T_map_base, q0, result.T_map_pregrasp, self.config.gripper_open, cancel) is None:
            return None
        return result

    # -- base -----------------------------------------------------------------------------------

    def base_path(self, grid: SemanticGrid, start, goal, cancel) -> NDArray[np.float64] | None:
        from motion.grid_planner import GridPlanner

        path = GridPlanner().plan(grid, np.asarray(start), np.asarray(goal), goal_tolerance=0.3)
        return None if path is None else path.points

    def path_follower(self, path: NDArray[np.float64]):
        from motion.path_follower import PathFollower

        return PathFollower(path)

    def standoff_pose(self, grid: SemanticGrid, cluster: Cluster, robot_xy, standoff: float, cancel):
        from motion.goals import standoff_pose

        return standoff_pose(grid, cluster, robot_xy, standoff)

    def next_frontier(self, grid: SemanticGrid, robot_xy, cancel):
        from motion.exploration import next_frontier

        return next_frontier(grid, robot_xy)
