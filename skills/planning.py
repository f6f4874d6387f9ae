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
    detail: Any = None  # the motion layer's own grasp object, for reports


class PathFollower(Protocol):
    def command(self, x: float, y: float, yaw: float) -> tuple[float, float, float, bool]:
        """Body velocity (vx, vy, wz) for the pose (map, m, rad); True when the path is done."""
        ...


class Planners(Protocol):
    def base_path(self, grid: SemanticGrid, start: tuple[float, float], goal: tuple[float, float], cancel: threading.Event) -> NDArray[np.float64] | None:
        """(N, 2) map path from start to goal avoiding lethal cells, or None."""
        ...

    def path_follower(self, path: NDArray[np.float64]) -> PathFollower:
        ...

    def standoff_pose(self, grid: SemanticGrid, cluster: Cluster, robot_xy: tuple[float, float], standoff: float, cancel: threading.Event) -> tuple[float, float, float] | None:
        """(x, y, yaw) facing `cluster` from a free cell about `standoff` m from its edge."""
        ...

    def next_frontier(self, grid: SemanticGrid, robot_xy: tuple[float, float], cancel: threading.Event) -> tuple[float, float] | None:
        ...

    def arm_to_pose(self, T_map_base: NDArray[np.float64], q0: NDArray[np.float64], T_map_target: NDArray[np.float64], gripper: float, cancel: threading.Event) -> Any:
        """A JointTrajectory from q0 to a gripper pose (IK + OMPL + ruckig), or None."""
        ...

    def arm_line(self, T_map_base: NDArray[np.float64], q0: NDArray[np.float64], T_map_target: NDArray[np.float64], gripper: float, cancel: threading.Event) -> Any:
        """A JointTrajectory moving the gripper on a straight line to the target, or None."""
        ...

    def arm_look_at(self, T_map_base: NDArray[np.float64], q0: NDArray[np.float64], point: NDArray[np.float64], distance: float, elevation: float, azimuth: float, cancel: threading.Event) -> Any:
        """A JointTrajectory to a pose whose approach axis points at `point` from `distance` m,
        `elevation` rad above it, `azimuth` rad around it from the robot's side; or None."""
        ...

    def arm_point_camera(self, T_map_base: NDArray[np.float64], q0: NDArray[np.float64], position: NDArray[np.float64], point: NDArray[np.float64], cancel: threading.Event) -> Any:
        """A JointTrajectory putting the gripper at `position` (map), approach axis at `point`."""
        ...

    def grasp_plan(self, part: Cluster, obj: Cluster, T_map_base: NDArray[np.float64], q0: NDArray[np.float64], cancel: threading.Event) -> GraspPlan | None:
        ...


def planners_for(ctx: Any) -> Planners:
    """The context's planners, building `MotionPlanners` on first use."""
    if ctx.planners is None:
        from skills.motion_planners import MotionPlanners

        ctx.planners = MotionPlanners(T_base_arm=ctx.T_base_arm, perception=ctx.perception, config=ctx.config)
    return ctx.planners
