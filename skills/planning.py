"""`Planners`: the one place where skills call `motion/`.

Skills ask for a base path, a standoff pose, a frontier, a path follower, arm trajectories and a
grasp plan through this protocol; `MotionPlanners` implements it with the project's planners
(affordance-aware A*, goal selection, frontier exploration, IK, OMPL, ruckig, grasp geometry).
A test can hand a context any object with these methods.

Every planning call gets the job's cancel `threading.Event`; OMPL uses it as its termination
condition, so a pre-empted skill stops planning at once. Frames: `map` unless named otherwise;
base poses are 4x4 `T_map_base`; arm joint vectors are (6,) rad.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from perception.types import Cluster, SemanticGrid


@dataclass(frozen=True)
class GraspPlan:
    """Where the open-push-close grasp goes, all `map` frame 4x4 gripper (`gripper_tcp`) poses.

    approach: (3,) unit push direction; push: push distance, m; lift: lift height, m.
    """

    T_map_pregrasp: NDArray[np.float64]
    T_map_grasp: NDArray[np.float64]
    T_map_lift: NDArray[np.float64]
    approach: NDArray[np.float64]
    push: float
    lift: float
    gripper_open: float | None = None  # rad; None: SkillConfig.gripper_open
    gripper_close: float | None = None  # rad; None: SkillConfig.gripper_closed
    detail: Any = None  # the motion layer's own grasp object, for reports


@dataclass(frozen=True)
class BaseGoal:
    """A standoff pose (x, y m, yaw rad in `map`) and the point (3,) of the receptacle it faces
    and the arm reaches from it; `within_reach` False: no free pose within the arm's reach was
    found, and this one only faces the point from farther out."""

    x: float
    y: float
    yaw: float
    target: NDArray[np.float64]
    within_reach: bool = True


class Follower(Protocol):
    def update(self, grid: SemanticGrid, pose: tuple[float, float, float]) -> tuple[float, float, float, str, bool]:
        """(vx, vy, wz, status, replanned) for this tick; status is "following", "turning",
        "arrived" or "blocked" (no path on this grid). Replans itself on a new grid."""
        ...


class Planners(Protocol):
    def follower(self, goal_xy: tuple[float, float], goal_yaw: float | None) -> Follower:
        """A path follower to the goal (map, m, rad; yaw None: any heading)."""
        ...

    def standoff_pose(
        self,
        grid: SemanticGrid,
        cluster: Cluster,
        robot_xy: tuple[float, float],
        standoff: float,
        cancel: threading.Event,
    ) -> BaseGoal | None:
        """A free, reachable pose about `standoff` m from the receptacle, facing it."""
        ...

    def reachable(self, T_map_base: NDArray[np.float64], point: NDArray[np.float64]) -> bool:
        """Can the arm put the gripper at `point` (map) with the base where it is?"""
        ...

    def next_frontier(
        self,
        grid: SemanticGrid,
        robot_xy: tuple[float, float],
        exclude: list[tuple[float, float]],
        cancel: threading.Event,
    ) -> tuple[float, float, float] | None:
        """The next-best frontier goal (x, y, yaw), skipping goals near `exclude`; None when done."""
        ...

    def arm_to_pose(
        self,
        T_map_base: NDArray[np.float64],
        q0: NDArray[np.float64],
        T_map_target: NDArray[np.float64],
        gripper: float,
        cancel: threading.Event,
    ) -> Any:
        """A JointTrajectory from q0 to a gripper pose (IK + OMPL + ruckig), or None."""
        ...

    def arm_to_joints(
        self,
        T_map_base: NDArray[np.float64],
        q0: NDArray[np.float64],
        q_goal: NDArray[np.float64],
        cancel: threading.Event,
    ) -> Any:
        """A JointTrajectory from q0 to the joint goal (OMPL + ruckig)."""
        ...

    def arm_line(
        self,
        T_map_base: NDArray[np.float64],
        q0: NDArray[np.float64],
        T_map_target: NDArray[np.float64],
        gripper: float,
        cancel: threading.Event,
    ) -> Any:
        """A JointTrajectory moving the gripper on a straight line to the target, or None."""
        ...

    def arm_look_at(
        self,
        T_map_base: NDArray[np.float64],
        q0: NDArray[np.float64],
        point: NDArray[np.float64],
        distance: float,
        elevation: float,
        azimuth: float,
        cancel: threading.Event,
    ) -> Any:
        """A JointTrajectory to a pose whose approach axis points at `point` from `distance` m,
        `elevation` rad above it, `azimuth` rad around it from the robot's side; or None."""
        ...

    def arm_point_camera(
        self,
        T_map_base: NDArray[np.float64],
        q0: NDArray[np.float64],
        position: NDArray[np.float64],
        point: NDArray[np.float64],
        cancel: threading.Event,
    ) -> Any:
        """A JointTrajectory putting the gripper at `position` (map), approach axis at `point`."""
        ...

    def grasp_plan(
        self,
        part: Cluster,
        obj: Cluster,
        T_map_base: NDArray[np.float64],
        q0: NDArray[np.float64],
        cancel: threading.Event,
        approach: NDArray[np.float64] | None = None,
    ) -> GraspPlan | None:
        """Open-push-close geometry for the part; `approach` (map, unit) overrides the choice."""
        ...


def planners_for(ctx: Any) -> Planners:
    """The context's planners, building `MotionPlanners` on first use."""
    if ctx.planners is None:
        from skills.motion_planners import MotionPlanners

        ctx.planners = MotionPlanners(T_base_arm=ctx.T_base_arm, perception=ctx.perception, config=ctx.config)
    return ctx.planners
