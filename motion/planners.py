"""The planning façade: what skills ask of `motion/`, behind one protocol.

`Planners` is the protocol skills call (a test hands a context any object with these methods);
`MotionPlanners` implements it with this layer:

- arm: IK (motion.ik) for the goal, OMPL (motion.arm_planner.ArmPlanner, RRTConnect) against the
  perception service's distance field, ruckig time parameterisation (motion.trajectory), all in
  the arm frame computed from the base pose at planning time. Straight-line gripper moves (the
  push, the lift, backing off) are IK along interpolated poses, each seeded by the last, checked
  against limits and self-collision only: the push is meant to touch the object. A joint goal
  outside the Z1's range (drivers/z1_model.py) is refused naming the joint, value and limit,
  never clipped;
- base: motion's path follower (affordance-aware search on the grid + pure pursuit, replanning
  on each new grid), standoff goal selection (`motion.base_goal.select_standoff`, whose
  `StandoffGoal` is the one base-goal type) and frontier exploration (`motion.exploration`);
- grasps: `motion.grasp.plan_grasp` (its `GraspPlan` is the one grasp type) and
  `linear_joint_path`.

Every planning call gets a cancel `threading.Event`; OMPL uses it as its termination condition,
so a pre-empted skill stops planning at once (`Cancelled`). A plan that cannot be made raises
`PlanningError` with the reason. Frames: `map` unless named otherwise; base poses are 4x4
`T_map_base`; arm joint vectors are (6,) rad.
"""

from __future__ import annotations

import threading
from dataclasses import replace
from typing import Any, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from drivers.messages import JointTrajectory
from drivers.z1_model import ARM_JOINTS, ARM_LOWER, ARM_UPPER
from motion.base_goal import StandoffGoal, StandoffSearch
from motion.grasp import GraspPlan
from perception.types import Cluster, PerceptionService, SemanticGrid

#: Slack on the joint range, rad: a goal read back from the arm at its hard stop reads a hair out.
LIMIT_SLACK = 1e-6


class PlanningError(Exception):
    """No plan: the message says why (no IK at a pose, OMPL found no path, no straight path)."""


class Cancelled(Exception):
    """Raised by work that noticed its cancel event was set."""


def check_cancelled(event: threading.Event, what: str = "work") -> None:
    """Raise `Cancelled` if `event` is set; call between the steps of long work."""
    if event.is_set():
        raise Cancelled(f"{what} cancelled")


def joint_range_error(q: Sequence[float]) -> str | None:
    """Why `q` (rad, joints 1..6) is outside the Z1's joint range (the first joint out, its
    value and limit), or None."""
    values = np.asarray(q, dtype=np.float64).reshape(-1)
    if values.shape != (len(ARM_JOINTS),):
        return f"joint goal must have {len(ARM_JOINTS)} values, got {values.size}"
    for name, value, lo, hi in zip(ARM_JOINTS, values, ARM_LOWER, ARM_UPPER):
        if not np.isfinite(value):
            return f"joint goal {name} = {value} is not a number"
        if value < lo - LIMIT_SLACK:
            return f"joint goal out of range: {name} = {value:.3f} rad is below its lower limit {lo:.3f} rad"
        if value > hi + LIMIT_SLACK:
            return f"joint goal out of range: {name} = {value:.3f} rad is above its upper limit {hi:.3f} rad"
    return None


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
    ) -> StandoffGoal | None:
        """A free, reachable pose about `standoff` m from the receptacle, facing it."""
        ...

    def reachable(self, T_map_base: NDArray[np.float64], point: NDArray[np.float64]) -> bool:
        """Can the arm put the gripper at `point` (map) with the base where it is, its body at
        the nominal standing height or in the stance for that point (`motion.stance`)?"""
        ...

    def next_frontier(
        self,
        grid: SemanticGrid,
        robot_xy: tuple[float, float],
        exclude: list[tuple[float, float]],
        cancel: threading.Event,
        home: tuple[float, float] | None = None,
    ) -> tuple[float, float, float] | None:
        """The next-best frontier goal (x, y, yaw), skipping goals near `exclude`, nearer `home`
        (map xy where the exploring began) preferred; None when done."""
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
    ) -> GraspPlan:
        """Open-push-close geometry for the part; `approach` (map, unit) overrides the choice."""
        ...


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


STANDOFF_CHECKS = 6
"""Base poses a grasp standoff search checks with `_grasp_from` (each up to four arm plans)."""
STANDOFF_AZIMUTHS = (np.pi / 4, -np.pi / 4, np.pi / 2, -np.pi / 2, 3 * np.pi / 4, -3 * np.pi / 4, np.pi)
"""rad off the robot's bearing to the part: the azimuths of the side approaches a grasp standoff
search tries round the part, nearest the robot's side first, when nothing from that side is
achievable from any base pose. A tool lying across the robot's view fits the jaws across its
handle only when approached along it, from one of its ends."""
STANDOFF_WINDOW = np.pi / 3
"""rad: `select_standoff`'s `approach_window` in the search round the part."""
AROUND_CHECKS = 2
"""Poses the costlier check (`_grasp_from`) is asked about per approach in the search round the
part (up to 28 approaches; `STANDOFF_CHECKS` each would be minutes of arm planning)."""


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
                raise PlanningError(
                    f"no IK for the gripper at {np.round(T_map_target[:3, 3], 2).tolist()}: {ik.reason}"
                )
            check_cancelled(cancel, "arm planning")
        plan = self.arm.plan(q0, ik.q, self.config.arm_plan_budget, cancel)
        check_cancelled(cancel, "arm planning")
        if not plan.solved:
            raise PlanningError(f"no arm plan: {plan.status} {plan.detail}".strip())
        return self._timed(plan.path, gripper)

    def arm_to_joints(self, T_map_base, q0, q_goal, cancel) -> JointTrajectory:
        q0 = self._start(q0)
        why = joint_range_error(q_goal)
        if why is not None:
            raise PlanningError(why)
        goal = np.clip(
            np.asarray(q_goal, dtype=np.float64), self.kinematics.lower, self.kinematics.upper
        )  # within LIMIT_SLACK
        with self._lock:
            self._scene(T_map_base)
        plan = self.arm.plan(q0, goal, self.config.arm_plan_budget, cancel)
        check_cancelled(cancel, "arm planning")
        if not plan.solved:
            raise PlanningError(f"no arm plan to the joint goal: {plan.status} {plan.detail}".strip())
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
            raise PlanningError(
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
            raise PlanningError(f"no straight gripper path to {np.round(T_map_target[:3, 3], 3).tolist()}")
        return self._timed(path, gripper)

    def grasp_plan(self, part: Cluster, obj: Cluster, T_map_base, q0, cancel, approach=None) -> GraspPlan:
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
            raise PlanningError(str(error)) from error
        check_cancelled(cancel, "grasp planning")
        return plan

    def grasp_reachable(self, T_map_base, q0, plan: GraspPlan, cancel) -> str | None:
        """None if the pre-grasp can be planned to and the push from there is a straight line
        the arm can follow (what the grasp will run); else why not."""
        try:
            trajectory = self.arm_to_pose(T_map_base, q0, plan.T_map_pregrasp, plan.gripper_open, cancel)
        except PlanningError as error:
            return str(error)
        from motion.grasp import linear_joint_path

        q_pre = np.asarray(trajectory.q[-1], dtype=np.float64) if trajectory is not None else self._start(q0)
        with self._lock:
            push = linear_joint_path(self.kinematics, q_pre, self.kinematics.T_arm_target(T_map_base, plan.T_map_grasp))
        return None if push is not None else "no straight push from the pre-grasp to the grasp pose"

    def grasp_standoff(
        self, grid: SemanticGrid, plan: GraspPlan, robot_xy, standoff: float, cancel
    ) -> StandoffGoal | None:
        """A base pose achieving the plan's approach at its grasp point; failing that (a top-down
        grasp beyond the arm's reach from anywhere beside a desk), one achieving the same part's
        grasp from the robot's side pitched down `SIDE_TILTS`, then `STEEP_TILTS` rad, as the
        grasp is planned again once the base is there; failing that, one for a side or steep
        approach from elsewhere round the part (`STANDOFF_AZIMUTHS`). A pose the costlier check
        accepts wins over one it refused (the first of those is the fallback). The goal names
        the approach it was chosen for."""
        from motion.base_goal import standoff_search
        from motion.grasp import SIDE_TILTS, STEEP_TILTS, azimuth_of

        prepared = standoff_search(grid, np.asarray(robot_xy, dtype=np.float64))
        goal = self._standoff_for(grid, plan, robot_xy, standoff, cancel, prepared=prepared)
        if goal is not None or self._grasp_points is None:
            return goal
        part = self._grasp_points[0]
        bearing = azimuth_of(part.mean(axis=0)[:2] - np.asarray(robot_xy, dtype=np.float64))
        fallback = None
        searches = [(bearing, t, None, STANDOFF_CHECKS) for t in (*SIDE_TILTS, *STEEP_TILTS)] + [
            (bearing + offset, t, STANDOFF_WINDOW, AROUND_CHECKS)
            for offset in STANDOFF_AZIMUTHS
            for t in (*STEEP_TILTS, *SIDE_TILTS)
        ]
        for azimuth, tilt, window, checks in searches:
            goal = self._side_standoff(grid, azimuth, tilt, robot_xy, standoff, cancel, window, checks, prepared)
            if goal is not None and goal.accepted is not False:
                return goal
            fallback = fallback or goal
        return fallback

    def _side_standoff(
        self,
        grid: SemanticGrid,
        azimuth: float,
        tilt: float,
        robot_xy,
        standoff: float,
        cancel,
        window: float | None = None,
        checks: int = STANDOFF_CHECKS,
        prepared: StandoffSearch | None = None,
    ) -> StandoffGoal | None:
        """`_standoff_for` the part's grasp along `side_approach(azimuth, tilt)`; None where
        the part does not fit the jaws that way."""
        from motion.grasp import GraspError, plan_grasp, side_approach

        assert self._grasp_points is not None
        part, obj = self._grasp_points
        try:
            alt = plan_grasp(part, obj, approach=side_approach(azimuth, tilt), lift_height=self.config.lift_height)
        except GraspError:
            return None
        if cancel is not None:
            check_cancelled(cancel, "grasp standoff")
        return self._standoff_for(grid, alt, robot_xy, standoff, cancel, window, checks, prepared)

    def _standoff_for(
        self,
        grid: SemanticGrid,
        plan: GraspPlan,
        robot_xy,
        standoff: float,
        cancel,
        window: float | None = None,
        checks: int = STANDOFF_CHECKS,
        prepared: StandoffSearch | None = None,
    ) -> StandoffGoal | None:
        """A base pose achieving the plan's approach at its grasp point from which, with the arm
        folded as for driving, a grasp of the part is reachable (`_grasp_from`); the
        position-and-approach IK alone let the base drive where the pre-grasp had no IK."""
        from motion.base_goal import B1_STAND_HEIGHT, select_standoff
        from motion.stance import object_body_height

        T_map_grasp, approach = plan.T_map_grasp, plan.approach
        target = np.asarray(T_map_grasp[:3, 3], dtype=np.float64)
        # the stance the skills will grasp from: the object's (its centroid's, as they see it)
        centroid_z = float(self._grasp_points[1][:, 2].mean()) if self._grasp_points is not None else target[2]
        height = B1_STAND_HEIGHT + object_body_height(centroid_z)
        rings = tuple(r for r in (standoff - 0.1, standoff, standoff + 0.1, standoff + 0.2, standoff + 0.3) if r > 0.3)
        goal = None
        for base_height in dict.fromkeys((B1_STAND_HEIGHT, height)):  # least body motion first
            goal = select_standoff(
                grid,
                np.asarray(robot_xy),
                target,
                self.kinematics,
                standoffs=rings,
                preferred=standoff,
                approach=np.asarray(approach, dtype=np.float64),
                accept=lambda T_map_base: self._grasp_from(T_map_base, plan, cancel),
                max_accepts=checks,
                base_height=base_height,
                approach_window=window,
                prepared=prepared,
            )
            if goal is not None and goal.accepted is not False:
                break
        return None if goal is None else replace(goal, target=target, approach=np.asarray(approach, dtype=np.float64))

    def _grasp_from(self, T_map_base, plan: GraspPlan, cancel) -> bool:
        """Whether, with the base at `T_map_base` and the arm folded as DriveTo leaves it, some
        grasp of the part is reachable (`grasp_reachable`: IK of the full pre-grasp pose with
        the jaws' roll, an arm plan there, the straight push): `plan`'s own, else the part
        planned again as part_query will plan it from there (top-down, then pitched down
        `SIDE_TILTS` and `STEEP_TILTS` from that pose's side). Checking `plan` alone refused the pose from
        which the kitchen's banana was then grasped with a grasp planned there."""
        from motion.grasp import SIDE_TILTS, STEEP_TILTS, GraspError, azimuth_of, plan_grasp, side_approach

        folded = np.zeros(6)  # skills' arm_stow_q
        if self.grasp_reachable(T_map_base, folded, plan, cancel) is None:
            return True
        if self._grasp_points is None:
            return False
        part, obj = self._grasp_points
        bearing = azimuth_of(part.mean(axis=0)[:2] - np.asarray(T_map_base[:2, 3], dtype=np.float64))
        approaches = [np.array([0.0, 0.0, -1.0])] + [side_approach(bearing, t) for t in (*SIDE_TILTS, *STEEP_TILTS)]
        for approach in approaches:
            try:
                alt = plan_grasp(part, obj, approach=approach, lift_height=self.config.lift_height)
            except GraspError:
                continue
            if self.grasp_reachable(T_map_base, folded, alt, cancel) is None:
                return True
        return False

    # -- base -----------------------------------------------------------------------------------

    def follower(self, goal_xy, goal_yaw):
        from motion.path_follower import PathFollower

        return _Follower(PathFollower(), goal_xy, goal_yaw)

    def standoff_pose(
        self, grid: SemanticGrid, cluster: Cluster, robot_xy, standoff: float, cancel
    ) -> StandoffGoal | None:
        from motion.base_goal import B1_STAND_HEIGHT, select_standoff

        target = reach_targets(cluster, robot_xy)
        # Nearer rings first: position-only IK still "reaches" from the far rings with the arm
        # stretched out, where no grasp orientation fits, and the path term would pick them for
        # being a few decimetres shorter to walk. Farther rings only when no near one is free.
        # On each, the nominal stand first, then each point's stance (`motion.stance`): the
        # stance's longer reach alone picked poses farther off, from which no grasp then fitted.
        for rings in ((standoff - 0.1, standoff), (standoff + 0.1, standoff + 0.2, standoff + 0.3)):
            rings = tuple(r for r in rings if r > 0.3)
            for height in (B1_STAND_HEIGHT, None):
                goal = select_standoff(
                    grid,
                    np.asarray(robot_xy),
                    target,
                    self.kinematics,
                    standoffs=rings,
                    preferred=standoff,
                    base_height=height,
                )
                if goal is not None:
                    served = target[0] if goal.target is None else goal.target
                    return replace(goal, target=np.asarray(served, dtype=np.float64))
        target = target[0]
        # nowhere the arm reaches it from (a car's trunk, a tall shelf): still go and face it,
        # from the cheapest free cell on wider rings; the arm skills that follow will say so
        return self._facing_pose(grid, robot_xy, target, [standoff + 0.1 * k for k in range(2, 16)])

    def _facing_pose(self, grid: SemanticGrid, robot_xy, target, radii) -> StandoffGoal | None:
        """The cheapest reachable free cell on the first of `radii` (m) round `target` that has
        one, facing it (`within_reach` False). The grid is grown to cover the robot first: at
        the start it stands on floor the head camera has not seen (about 1 m round the body),
        off the grid, and the search from there found nothing."""
        from motion.grid_planner import GridPlanner, cover

        planner = GridPlanner()
        grid = cover(grid, np.asarray(robot_xy, dtype=np.float64).reshape(1, 2))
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
        return StandoffGoal(
            x,
            y,
            float(np.arctan2(target[1] - y, target[0] - x)),
            score=best[0],
            target=np.asarray(target, dtype=np.float64),
            within_reach=False,
        )

    def reachable(self, T_map_base, point) -> bool:
        from motion.base_goal import B1_STAND_HEIGHT
        from motion.ik import IKOptions, reach
        from motion.stance import base_height_for

        point = np.asarray(point, dtype=np.float64)
        T = np.array(T_map_base, dtype=np.float64)
        for height in dict.fromkeys((B1_STAND_HEIGHT, base_height_for(float(point[2])))):
            T[2, 3] = height  # standing as it does when it walks, else in the point's stance
            with self._lock:
                if reach(self.kinematics, T, point, options=IKOptions(max_seeds=4)).success:
                    return True
        return False

    def next_frontier(self, grid: SemanticGrid, robot_xy, exclude, cancel, home=None):
        from motion.exploration import next_frontier

        goal = next_frontier(
            grid, np.asarray(robot_xy), exclude=list(exclude), home=None if home is None else np.asarray(home)
        )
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
