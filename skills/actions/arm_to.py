"""`ArmTo`: move the Z1 to a joint goal, a gripper pose or a camera view by a planned trajectory.

The plan (IK, OMPL, ruckig: the context's planners, motion/planners.py) runs as a job on
`ctx.worker`; `update` only polls it, streams the trajectory with `ArmHandle.follow`, and
succeeds once the driver finished and the measured joints are within `tolerance` rad of the
trajectory's end. A goal may be a list of alternatives, tried in order inside the one job: the
first that plans wins, and if none does the action fails with the *first* alternative's reason
(`first_plan`: the configured view, then lower and farther ones).

    planning --(job done)--> moving --(driver done, q at goal)--> SUCCESS
        \\--(no plan)--> FAILURE     \\--(2 x duration + 2 s)--> FAILURE

A joint goal outside the Z1's range (drivers/z1_model.py, from the URDF) fails at once with the
joint, the value and the limit: it is never clipped into a different goal.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from drivers.messages import JointTrajectory
from motion.planners import PlanningError, joint_range_error
from skills.base import Action, Skill, SkillFailure, Source
from skills.context import RobotContext

Plan = Callable[[threading.Event], JointTrajectory | None]

__all__ = ["ArmGoal", "ArmMotion", "ArmTo", "Joints", "LookAt", "Pose", "first_plan", "joint_range_error"]


@dataclass(frozen=True)
class Joints:
    """A joint goal: (6,) rad, joints 1..6."""

    q: Sequence[float]


@dataclass(frozen=True)
class Pose:
    """A `map` gripper (`gripper_tcp`) pose, 4x4. `line`: a straight gripper path (push, lift,
    back off) instead of a planned one; `gripper`: the opening the trajectory commands (rad;
    None: none)."""

    T_map: NDArray[np.float64]
    gripper: float | None = None
    line: bool = False


@dataclass(frozen=True)
class LookAt:
    """The gripper (and wrist camera) `distance` m from `point` (map, m), its approach axis at
    it from `elevation` rad above the horizontal and `azimuth` rad around the vertical from the
    robot's side."""

    point: NDArray[np.float64]
    distance: float
    elevation: float
    azimuth: float = 0.0


ArmGoal = Joints | Pose | LookAt


def first_plan(attempts: Sequence[Callable[[], Any]], prefix: str = "") -> Any:
    """The first attempt that returns without `SkillFailure` / `PlanningError`; else SkillFailure with the first
    attempt's reason (the preferred one is the one worth reporting), prefixed by `prefix`."""
    reasons: list[str] = []
    for attempt in attempts:
        try:
            return attempt()
        except (SkillFailure, PlanningError) as error:
            reasons.append(str(error))
    raise SkillFailure(prefix + (reasons[0] if reasons else "nothing to plan"))


def plan_goal(planners: Any, T_map_base: NDArray, q0: NDArray, goal: ArmGoal, cancel: threading.Event) -> Any:
    """One planners call for `goal` (raises SkillFailure when there is no plan)."""
    if isinstance(goal, Joints):
        return planners.arm_to_joints(T_map_base, q0, np.asarray(goal.q, dtype=np.float64), cancel)
    if isinstance(goal, LookAt):
        return planners.arm_look_at(T_map_base, q0, goal.point, goal.distance, goal.elevation, goal.azimuth, cancel)
    if goal.line:
        return planners.arm_line(T_map_base, q0, goal.T_map, goal.gripper, cancel)
    return planners.arm_to_pose(T_map_base, q0, goal.T_map, goal.gripper, cancel)


class ArmMotion:
    """One planned arm motion polled from a behaviour's ticks (ArmTo's, and DriveTo's stow)."""

    def __init__(self, host: Skill, what: str, plan: Plan, tolerance: float = 0.05) -> None:
        self.host = host
        self.what = what
        self.tolerance = tolerance
        self.trajectory: Any = None
        self.state = "planning"
        self._job = host.start_job(f"plan:{what}", plan)
        self._started = 0.0

    def poll(self) -> bool:
        """Advance; True once the arm reached the goal. Raises SkillFailure on failure."""
        ctx = self.host.ctx
        if self.state == "planning":
            outcome = self.host.job_result(self._job)
            if outcome is None:
                return False
            if outcome.value is None:
                raise SkillFailure(f"{self.what}: no arm plan found")
            self.trajectory = outcome.value
            ctx.arm.follow(self.trajectory)
            self.host.log("arm_follow", move=self.what, duration=float(self.trajectory.duration))
            self._started = ctx.clock.now()
            self.state = "moving"
            return False
        if self.state == "moving":
            late = ctx.clock.now() - self._started > 2.0 * float(self.trajectory.duration) + 2.0
            if ctx.arm.is_moving():
                if late:
                    raise SkillFailure(f"{self.what}: arm did not finish its trajectory")
                return False
            error = float(np.max(np.abs(ctx.arm.q() - np.asarray(self.trajectory.q)[-1, :6])))
            if error > self.tolerance:
                if late:
                    raise SkillFailure(f"{self.what}: arm stopped {error:.3f} rad from its goal")
                return False
            self.state = "done"
        return self.state == "done"


class ArmTo(Action):
    """Move the arm to `goal` (a `Source` of an `ArmGoal` or a list of alternatives), planned in
    a job; SUCCESS with the arm there (measured), FAILURE with the planner's or driver's reason."""

    uses_arm = True

    def __init__(
        self,
        ctx: RobotContext,
        goal: Source,
        what: str | Callable[[], str] = "arm move",
        tolerance: float = 0.05,
        prefix: str = "",
        name: str = "ArmTo",
    ) -> None:
        super().__init__(name, ctx)
        self.goal = self.source(goal)
        self.what = what
        self.tolerance = tolerance
        self.prefix = prefix
        self.motion: ArmMotion | None = None

    def on_start(self) -> None:
        self.motion = None

    def step(self) -> Status:
        if self.motion is None:
            goals = self.resolve(self.goal)
            goals = list(goals) if isinstance(goals, (list, tuple)) else [goals]
            if not goals or any(g is None for g in goals):
                return self.fail(f"{self.name}: no arm goal")
            for goal in goals:
                if isinstance(goal, Joints):
                    error = joint_range_error(goal.q)
                    if error is not None:
                        return self.fail(error)
            self.motion = ArmMotion(self, self._what(), self._plan(goals), self.tolerance)
        return Status.SUCCESS if self.motion.poll() else Status.RUNNING

    def _what(self) -> str:
        return self.what() if callable(self.what) else self.what

    def _plan(self, goals: list[ArmGoal]) -> Plan:
        from skills.context import planners_for

        planners, T_map_base, q0, prefix = planners_for(self.ctx), self.ctx.T_map_base(), self.ctx.arm.q(), self.prefix

        def plan(cancel: threading.Event) -> Any:
            return first_plan([lambda g=g: plan_goal(planners, T_map_base, q0, g, cancel) for g in goals], prefix)

        return plan
