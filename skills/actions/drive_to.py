"""`DriveTo`: drive the base to a goal on the semantic grid through the planners' path follower.

Each tick the follower (motion's affordance-aware A* + pure pursuit) turns the latest grid and
the base pose (`map`, m, rad) into a velocity; every `replan_period` s a head frame is integrated
and a fresh grid fetched, and the follower replans on it (a person who walked onto the path
makes it go round, or report "blocked"). Blocked on `max_blocked` fresh grids in a row fails with
"path blocked"; no 10 cm of progress in `stall_time` s fails with "stuck". SUCCESS when the
follower reports "arrived" and the base's odometry confirms it is within `tolerance` m of the
goal; "arrived" farther away (the follower stopped where the body fits, short of the goal) fails
after 10 ticks. The arm is folded to `arm_stow_q` first when it is out (a raised arm would sweep
obstacles, and the head camera would map it as one).

The goal is a `Source` of (x, y) or (x, y, yaw) in `map` (m, rad; yaw None: any heading),
resolved when the action starts.
"""

from __future__ import annotations

import threading
from typing import Any, Mapping

import numpy as np
from py_trees.common import Access, Status

from drivers.transforms import yaw_of
from skills import keys
from skills.actions.arm_to import ArmMotion
from skills.base import Action, SkillFailure, Source
from skills.context import RobotContext

#: Ticks of "arrived" farther than the tolerance before the drive fails (the base may still settle).
ARRIVED_TICKS = 10
#: Progress that counts against the stall check, m.
PROGRESS = 0.1


class DriveTo(Action):
    """Drive to `goal` over the grid with `affordances` (text -> cost; None: plain floor)."""

    uses_base = True

    def __init__(
        self,
        ctx: RobotContext,
        goal: Source,
        affordances: Mapping[str, float] | None = None,
        tolerance: Source = 0.25,
        stall_time: float = 8.0,
        max_blocked: int = 6,
        publish_path: bool = False,
        name: str = "DriveTo",
    ) -> None:
        super().__init__(name, ctx)
        self.goal = self.source(goal)
        self.affordances = dict(affordances) if affordances is not None else None
        self.tolerance_source = tolerance
        self.stall_time = stall_time
        self.max_blocked = max_blocked
        self.publish_path = publish_path
        if publish_path:
            self.bb.register_key(keys.BASE_PATH, access=Access.WRITE)
        self.goal_xy = (0.0, 0.0)

    def on_start(self) -> None:
        from skills.context import planners_for

        goal = self.resolve(self.goal)
        if goal is None:
            raise SkillFailure(f"{self.name}: no goal")
        ctx = self.ctx
        self.goal_xy = (float(goal[0]), float(goal[1]))
        self.goal_yaw = float(goal[2]) if len(goal) > 2 and goal[2] is not None else None
        self.tolerance = float(self.resolve(self.tolerance_source))
        self.follower: Any = planners_for(ctx).follower(self.goal_xy, self.goal_yaw)
        self.grid = ctx.perception.grid(self.affordances)
        self.blocked = 0
        self._arrived_ticks = 0
        self.status_text = "following"
        self.uses_arm = False
        self._stow: ArmMotion | None = None
        if _arm_out(ctx):
            self._stow = self._stow_motion()
            self.uses_arm = True  # the stow is this action's arm motion: held when it stops
        self._last_refresh = ctx.clock.now()
        self._progress_xy = ctx.T_map_base()[:2, 3].copy()
        self._progress_t = ctx.clock.now()

    def initialise(self) -> None:
        # a goal that cannot be resolved fails on the first tick, not inside initialise
        self._start_error: str | None = None
        try:
            super().initialise()
        except SkillFailure as error:
            self._start_error = str(error)

    def distance_to_goal(self) -> float:
        xy = self.ctx.T_map_base()[:2, 3]
        return float(np.hypot(xy[0] - self.goal_xy[0], xy[1] - self.goal_xy[1]))

    def step(self) -> Status:
        if self._start_error is not None:
            return self.fail(self._start_error)
        return Status.SUCCESS if self._poll() else Status.RUNNING

    def _poll(self) -> bool:
        """One tick of driving; True once arrived (checked from odometry). Raises SkillFailure."""
        ctx = self.ctx
        now = ctx.clock.now()
        if self._stow is not None:
            ctx.base.stop()
            if not self._stow.poll():
                self._progress_t = now
                return False
            self._stow = None
        if now - self._last_refresh >= ctx.config.replan_period:
            self._last_refresh = now
            self.integrate(ctx.head_camera.capture())
            self.grid = ctx.perception.grid(self.affordances)
            if self.status_text == "blocked":
                self.blocked += 1
                if self.blocked >= self.max_blocked:
                    ctx.base.stop()
                    raise SkillFailure(f"path blocked to ({self.goal_xy[0]:.2f}, {self.goal_xy[1]:.2f})")
        T = ctx.T_map_base()
        vx, vy, wz, status, replanned = self.follower.update(self.grid, (float(T[0, 3]), float(T[1, 3]), yaw_of(T)))
        if replanned:
            points = getattr(getattr(self.follower, "path", None), "points", None)
            if points is not None and self.publish_path:
                self.write(keys.BASE_PATH, np.asarray(points))
            self.log("base_plan", status=status, goal=list(self.goal_xy))
        self.status_text = status
        if status == "arrived":
            ctx.base.stop()
            if self.distance_to_goal() <= self.tolerance:
                return True
            self._arrived_ticks += 1
            if self._arrived_ticks >= ARRIVED_TICKS:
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
        if np.linalg.norm(xy - self._progress_xy) > PROGRESS or self.status_text == "turning":
            self._progress_xy = xy.copy()
            self._progress_t = now
        elif now - self._progress_t > self.stall_time:
            self.ctx.base.stop()
            raise SkillFailure(f"stuck: no progress for {self.stall_time:g} s")

    def _stow_motion(self) -> ArmMotion:
        from skills.context import planners_for

        ctx = self.ctx
        planners, q0 = planners_for(ctx), ctx.arm.q()
        goal, T_map_base = np.asarray(ctx.config.arm_stow_q, dtype=np.float64), ctx.T_map_base()

        def plan(cancel: threading.Event) -> Any:
            return planners.arm_to_joints(T_map_base, q0, goal, cancel)

        return ArmMotion(self, "stow arm", plan, tolerance=0.1)


def _arm_out(ctx: Any) -> bool:
    """True if the arm is away from its stowed pose (more than 0.1 rad on a joint)."""
    return bool(np.max(np.abs(ctx.arm.q() - np.asarray(ctx.config.arm_stow_q))) > 0.1)
