"""`BaseMove`: drive the base to a goal on the semantic grid, replanning as the map changes.

Shared by Explore, NavigateTo (and their recoveries). Each tick the follower (motion's path
follower: affordance-aware A* + pure pursuit) turns the latest grid and the base pose into a
velocity; every `replan_period` s a head frame is integrated and a fresh grid fetched, and the
follower replans on it (a person who walked onto the path makes it go round, or report
"blocked"). Blocked on `max_blocked` fresh grids in a row fails with "path blocked"; no 10 cm of
progress in `stall_time` s fails with "stuck". Done when the follower reports "arrived" and the
base's odometry confirms it is within `tolerance` of the goal; "arrived" farther away (the
follower stopped where the body fits, short of the goal) fails after 10 ticks.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from drivers.transforms import yaw_of
from skills.base import Skill, SkillFailure


class BaseMove:
    """Drive the base to `goal` = (x, y) or (x, y, yaw) in `map` over the grid."""

    def __init__(
        self,
        skill: Skill,
        goal: tuple[float, ...],
        affordances: Mapping[str, float] | None,
        tolerance: float,
        stall_time: float = 8.0,
        max_blocked: int = 6,
    ) -> None:
        self.skill = skill
        self.goal_xy = (float(goal[0]), float(goal[1]))
        self.goal_yaw = float(goal[2]) if len(goal) > 2 and goal[2] is not None else None
        self.affordances = dict(affordances) if affordances is not None else None
        self.tolerance = tolerance
        self.stall_time = stall_time
        self.max_blocked = max_blocked
        ctx = skill.ctx
        self.follower: Any = ctx_planners(ctx).follower(self.goal_xy, self.goal_yaw)
        self.grid = ctx.perception.grid(self.affordances)
        self.blocked = 0
        self._arrived_ticks = 0
        self.status = "following"
        self._stow: Any = None  # an ArmMove folding the arm before the base drives
        if _arm_out(ctx):
            self._stow = _stow_move(skill)
        self._last_refresh = ctx.clock.now()
        self._progress_xy = ctx.T_map_base()[:2, 3].copy()
        self._progress_t = ctx.clock.now()

    def distance_to_goal(self) -> float:
        xy = self.skill.ctx.T_map_base()[:2, 3]
        return float(np.hypot(xy[0] - self.goal_xy[0], xy[1] - self.goal_xy[1]))

    def poll(self) -> bool:
        """Advance one tick; True once arrived (checked from odometry). Raises SkillFailure."""
        ctx = self.skill.ctx
        now = ctx.clock.now()
        if self._stow is not None:  # drive with the arm folded: it must not sweep or be seen as an obstacle
            ctx.base.stop()
            if not self._stow.poll():
                self._progress_t = now
                return False
            self._stow = None
        if now - self._last_refresh >= ctx.config.replan_period:
            self._last_refresh = now
            self.skill.integrate(ctx.head_camera.capture())
            self.grid = ctx.perception.grid(self.affordances)
            if self.status == "blocked":
                self.blocked += 1
                if self.blocked >= self.max_blocked:
                    ctx.base.stop()
                    raise SkillFailure(f"path blocked to ({self.goal_xy[0]:.2f}, {self.goal_xy[1]:.2f})")
        T = ctx.T_map_base()
        vx, vy, wz, status, replanned = self.follower.update(self.grid, (float(T[0, 3]), float(T[1, 3]), yaw_of(T)))
        if replanned:
            path = getattr(self.follower, "path", None)
            points = getattr(path, "points", None)
            if points is not None:
                self.skill.write_path(np.asarray(points))
            self.skill.log("base_plan", status=status, goal=list(self.goal_xy))
        self.status = status
        if status == "arrived":
            ctx.base.stop()
            if self.distance_to_goal() <= self.tolerance:
                return True
            self._arrived_ticks += 1  # "arrived" short of the goal may still be settling
            if self._arrived_ticks >= 10:
                # the follower stopped where the body fits, farther than this move accepts
                raise SkillFailure(
                    f"stopped {self.distance_to_goal():.2f} m short of ({self.goal_xy[0]:.2f}, {self.goal_xy[1]:.2f}): the body does not fit there"
                )
        if status == "blocked":
            ctx.base.stop()
            self._progress_t = now  # waiting for a new grid is not being stuck
            return False
        self.blocked = 0
        if status != "arrived":
            self._check_progress(now, T)
        ctx.base.set_velocity(vx, vy, wz)
        return False

    def _check_progress(self, now: float, T: np.ndarray) -> None:
        xy = T[:2, 3]
        if np.linalg.norm(xy - self._progress_xy) > 0.1 or self.status == "turning":
            self._progress_xy = xy.copy()
            self._progress_t = now
        elif now - self._progress_t > self.stall_time:
            self.skill.ctx.base.stop()
            raise SkillFailure(f"stuck: no progress for {self.stall_time:g} s")


def _arm_out(ctx: Any) -> bool:
    """True if the arm is away from its stowed pose."""
    return bool(np.max(np.abs(ctx.arm.q() - np.asarray(ctx.config.arm_stow_q))) > 0.1)


def _stow_move(skill: Skill) -> Any:
    from skills.arm_moves import ArmMove

    ctx = skill.ctx
    planners, q0, goal = ctx_planners(ctx), ctx.arm.q(), np.asarray(ctx.config.arm_stow_q, dtype=np.float64)
    T_map_base = ctx.T_map_base()
    return ArmMove(
        skill, "stow arm", lambda cancel: planners.arm_to_joints(T_map_base, q0, goal, cancel), goal_tolerance=0.1
    )


def ctx_planners(ctx: Any) -> Any:
    """The context's `Planners`, built on first use (skills/planning.py)."""
    from skills.planning import planners_for

    return planners_for(ctx)
