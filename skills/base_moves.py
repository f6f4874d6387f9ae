"""`BaseMove`: plan a base path on the semantic grid in a job, follow it, replan as the map changes.

Shared by Explore, NavigateTo (and their recoveries). Each tick: command the follower's velocity;
every `replan_period` s, integrate a head frame, fetch a fresh grid and, if the remaining path
now crosses a lethal cell (a person walked in), replan from where the robot is. Progress is
checked from odometry: no progress for `stall_time` s fails with "stuck".
"""

from __future__ import annotations

import threading
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from drivers.transforms import yaw_of
from perception.types import SemanticGrid
from skills.base import Skill, SkillFailure


class BaseMove:
    """Drive the base to `goal_xy` (map, m) over the grid, with `affordances` costs."""

    def __init__(
        self,
        skill: Skill,
        goal_xy: tuple[float, float],
        affordances: Mapping[str, float],
        tolerance: float,
        stall_time: float = 6.0,
        max_replans: int = 8,
    ) -> None:
        self.skill = skill
        self.goal_xy = (float(goal_xy[0]), float(goal_xy[1]))
        self.affordances = dict(affordances)
        self.tolerance = tolerance
        self.stall_time = stall_time
        self.max_replans = max_replans
        self.path: NDArray[np.float64] | None = None
        self.replans = 0
        self.follower: Any = None
        self._job = None
        self._last_check = skill.ctx.clock.now()
        self._progress_xy = skill.ctx.T_map_base()[:2, 3].copy()
        self._progress_t = skill.ctx.clock.now()
        self._plan()

    def _plan(self) -> None:
        ctx = self.skill.ctx
        grid = ctx.perception.grid(self.affordances)
        start = ctx.T_map_base()[:2, 3].copy()
        planners = ctx_planners(ctx)
        goal = self.goal_xy

        def plan(cancel: threading.Event) -> NDArray[np.float64] | None:
            return planners.base_path(grid, (float(start[0]), float(start[1])), goal, cancel)

        self._job = self.skill.start_job("plan_base", plan)
        self.follower = None

    def distance_to_goal(self) -> float:
        xy = self.skill.ctx.T_map_base()[:2, 3]
        return float(np.hypot(xy[0] - self.goal_xy[0], xy[1] - self.goal_xy[1]))

    def poll(self) -> bool:
        """Advance one tick; True once within `tolerance` of the goal. Raises SkillFailure."""
        ctx = self.skill.ctx
        if self.distance_to_goal() <= self.tolerance:
            ctx.base.stop()
            return True
        if self.follower is None:
            outcome = self.skill.job_result(self._job)
            if outcome is None:
                ctx.base.stop()
                return False
            if outcome.value is None or len(outcome.value) == 0:
                raise SkillFailure(f"no path to ({self.goal_xy[0]:.2f}, {self.goal_xy[1]:.2f})")
            self.path = np.asarray(outcome.value, dtype=np.float64)
            self.follower = ctx_planners(ctx).path_follower(self.path)
            self.skill.write_path(self.path)
            self.skill.log("base_path", n=int(len(self.path)), replans=self.replans)
        now = ctx.clock.now()
        if now - self._last_check >= ctx.config.replan_period:
            self._last_check = now
            ctx.perception.integrate(ctx.head_camera.capture())
            if self._blocked(ctx.perception.grid(self.affordances)):
                ctx.base.stop()
                self.replans += 1
                if self.replans > self.max_replans:
                    raise SkillFailure("path blocked: too many replans")
                self.skill.log("base_replan", reason="path blocked", replans=self.replans)
                self._plan()
                return False
        self._check_progress(now)
        T = ctx.T_map_base()
        vx, vy, wz, finished = self.follower.command(float(T[0, 3]), float(T[1, 3]), yaw_of(T))
        if finished:
            ctx.base.stop()
            if self.distance_to_goal() <= self.tolerance:
                return True
            self.replans += 1
            if self.replans > self.max_replans:
                raise SkillFailure(f"path ended {self.distance_to_goal():.2f} m from the goal")
            self._plan()
            return False
        ctx.base.set_velocity(vx, vy, wz)
        return False

    def _blocked(self, grid: SemanticGrid) -> bool:
        """True if any cell of the path still ahead is lethal on the new grid."""
        if self.path is None:
            return False
        xy = self.skill.ctx.T_map_base()[:2, 3]
        ahead = self.path[int(np.argmin(np.linalg.norm(self.path - xy, axis=1))) :]
        for x, y in ahead[1:]:
            i, j = grid.cell_of(float(x), float(y))
            if 0 <= i < grid.shape[0] and 0 <= j < grid.shape[1] and not np.isfinite(grid.cost[i, j]):
                return True
        return False

    def _check_progress(self, now: float) -> None:
        xy = self.skill.ctx.T_map_base()[:2, 3]
        if np.linalg.norm(xy - self._progress_xy) > 0.1:
            self._progress_xy = xy.copy()
            self._progress_t = now
        elif now - self._progress_t > self.stall_time:
            raise SkillFailure(f"stuck: no progress for {self.stall_time:g} s")


def ctx_planners(ctx: Any) -> Any:
    """The context's `Planners`, built on first use (skills/planning.py)."""
    from skills.planning import planners_for

    return planners_for(ctx)
