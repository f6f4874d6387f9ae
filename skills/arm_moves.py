"""`ArmMove`: plan an arm motion in a job, stream it, and wait until the arm is there.

Shared by the skills that move the arm (search_object's raised camera, wrist_multiview, grasp).
A move is a small state machine polled from the skill's `step`:

    planning --(job done)--> moving --(driver done, q at goal)--> done
                 \\--(no plan)--> failed        \\--(timeout)--> failed

`cancel()` (the skill's terminate) cancels the planning job; the skill's terminate holds the arm.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np

from drivers.messages import JointTrajectory
from skills.base import Skill, SkillFailure

Plan = Callable[[threading.Event], JointTrajectory | None]


class ArmMove:
    """One planned arm motion, driven from a skill's ticks."""

    def __init__(self, skill: Skill, name: str, plan: Plan, goal_tolerance: float = 0.05) -> None:
        self.skill = skill
        self.name = name
        self.goal_tolerance = goal_tolerance
        self.trajectory: Any = None
        self.state = "planning"
        self._job = skill.start_job(f"plan:{name}", plan)
        self._started = 0.0

    @property
    def done(self) -> bool:
        return self.state == "done"

    def poll(self) -> bool:
        """Advance; True once the arm reached the goal. Raises SkillFailure on failure."""
        ctx = self.skill.ctx
        if self.state == "planning":
            outcome = self.skill.job_result(self._job)
            if outcome is None:
                return False
            if outcome.value is None:
                raise SkillFailure(f"{self.name}: no arm plan found")
            self.trajectory = outcome.value
            ctx.arm.follow(self.trajectory)
            self.skill.log("arm_follow", move=self.name, duration=float(trajectory_duration(self.trajectory)))
            self._started = ctx.clock.now()
            self.state = "moving"
            return False
        if self.state == "moving":
            if ctx.arm.is_moving():
                if ctx.clock.now() - self._started > 2.0 * trajectory_duration(self.trajectory) + 2.0:
                    raise SkillFailure(f"{self.name}: arm did not finish its trajectory")
                return False
            error = float(np.max(np.abs(ctx.arm.q() - final_q(self.trajectory))))
            if error > self.goal_tolerance:
                if ctx.clock.now() - self._started > 2.0 * trajectory_duration(self.trajectory) + 2.0:
                    raise SkillFailure(f"{self.name}: arm stopped {error:.3f} rad from its goal")
                return False
            self.state = "done"
        return self.state == "done"


def trajectory_duration(trajectory: JointTrajectory) -> float:
    """Duration of a JointTrajectory, s."""
    return float(trajectory.duration)


def final_q(trajectory: JointTrajectory) -> np.ndarray:
    """The last joint sample of a JointTrajectory, rad (6,)."""
    return np.asarray(trajectory.q)[-1, :6]
