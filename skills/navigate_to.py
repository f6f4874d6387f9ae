"""NavigateTo: walk to a standoff pose facing a receptacle found by text.

locate(target, negatives) → best cluster → standoff pose (motion's goal selection: free, facing
the receptacle, arm's reach) → affordance-aware A* on the grid (the mission's `avoid` texts cost
`avoid_cost` per metre, people are lethal) → path follower, replanning when the grid changes → turn to face the target.

Success is checked from the base's state: within `goal_tolerance_xy` of the goal and heading
within `goal_tolerance_yaw` of the direction to the receptacle's point the standoff was chosen
for (on its top, on the robot's side: what the arm will reach). When no pose within the arm's
reach is free and the nearest one facing the receptacle is farther than `facing_max_distance`
(a person stands in the way), it waits `blocked_patience` s for the way to clear, re-planning,
and then fails: stopping far off is not arriving.

Reads: SEEN_TARGETS (a hint from Explore). Writes: RECEPTACLE_CLUSTER, BASE_GOAL, BASE_PATH.
"""

from __future__ import annotations

import math
import threading
from typing import Sequence

import numpy as np
from py_trees.common import Status
from pydantic import Field

from drivers.transforms import se2, yaw_of
from perception.types import Cluster
from skills import keys
from skills.base import Skill
from skills.base_moves import BaseMove, ctx_planners
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams, Text, TextList

#: Texts that are always lethal to the base planner.
ALWAYS_AVOID = ("person",)


def affordance_costs(avoid: Sequence[str], avoid_cost: float) -> dict[str, float]:
    """Grid affordances for a mission's avoided texts: each a finite cost (per cell, scaled by
    its score), people always lethal.

    Avoided ground (a lawn) is a large finite cost, not lethal: lethal areas are inflated by the
    robot's size, which would close the gaps beside them (a 1 m strip between a lawn and a car);
    a finite cost keeps the path off it wherever any way round exists.
    """
    costs = {text: float(avoid_cost) for text in avoid}
    costs.update({text: math.inf for text in ALWAYS_AVOID})
    return costs


def facing_error(T_map_base: np.ndarray, target_xy: Sequence[float]) -> float:
    """Signed heading error (rad) from the base's heading to the direction of `target_xy`."""
    dx, dy = target_xy[0] - T_map_base[0, 3], target_xy[1] - T_map_base[1, 3]
    return math.remainder(math.atan2(dy, dx) - yaw_of(T_map_base), math.tau)


class NavigateTo(Skill):
    """Navigate to the receptacle named by `target`, staying off `avoid`."""

    reads = (keys.SEEN_TARGETS,)
    writes = (keys.RECEPTACLE_CLUSTER, keys.BASE_GOAL, keys.BASE_PATH)
    uses_base = True

    def __init__(
        self,
        ctx: RobotContext,
        target: str,
        avoid: Sequence[str] = (),
        negatives: Sequence[str] = (),
        name: str = "NavigateTo",
        turn_rate: float = 0.5,
    ) -> None:
        super().__init__(name, ctx)
        if not target:
            raise ValueError(f"{name}: target text is required")
        self.target = target
        self.avoid = list(avoid)
        self.negatives = list(negatives) or None
        self.turn_rate = turn_rate
        self.affordances = affordance_costs(self.avoid, ctx.config.avoid_cost)

    def on_start(self) -> None:
        self.phase = "locate"
        self.cluster: Cluster | None = None
        self.goal: tuple[float, float, float] | None = None
        self.face_xy: tuple[float, float] = (0.0, 0.0)
        self._job = None
        self._move: BaseMove | None = None
        self._blocked_since: float | None = None
        self._retry_at = 0.0

    def step(self) -> Status:
        if self.phase == "locate":
            return self._locate()
        if self.phase == "wait":
            if self.ctx.clock.now() < self._retry_at:
                return Status.RUNNING
            self.integrate(self.ctx.head_camera.capture())  # has the way cleared?
            self.phase = "standoff"
        if self.phase == "standoff":
            return self._standoff()
        if self.phase == "drive":
            assert self._move is not None
            if self._move.poll():
                self.phase = "face"
            return Status.RUNNING
        return self._face()

    def _locate(self) -> Status:
        if self._job is None:
            perception = self.ctx.perception
            self.integrate(self.ctx.head_camera.capture())
            target, negatives = self.target, self.negatives

            def locate(cancel: threading.Event) -> list[Cluster]:
                return perception.locate(target, negatives)

            self._job = self.start_job("locate", locate)
        outcome = self.job_result(self._job)
        if outcome is None:
            return Status.RUNNING
        self._job = None
        clusters = [c for c in outcome.value if c.score >= self.ctx.config.min_cluster_score]
        if not clusters:
            hint = (self.read(keys.SEEN_TARGETS) or {}).get(self.target)
            if hint is None:
                return self.fail(f"target not found: {self.target!r}")
            clusters = [hint]
        self.cluster = clusters[0]
        self.log(
            "target_located",
            text=self.target,
            centroid=[float(v) for v in self.cluster.centroid],
            score=float(self.cluster.score),
        )
        self.phase = "standoff"
        return Status.RUNNING

    def _standoff(self) -> Status:
        assert self.cluster is not None
        if self._job is None:
            grid = self.ctx.perception.grid(self.affordances)
            xy = self.ctx.T_map_base()[:2, 3]
            planners, cluster, standoff = ctx_planners(self.ctx), self.cluster, self.ctx.config.standoff

            def choose(cancel: threading.Event):
                return planners.standoff_pose(grid, cluster, (float(xy[0]), float(xy[1])), standoff, cancel)

            self._job = self.start_job("standoff", choose)
        outcome = self.job_result(self._job)
        if outcome is None:
            return Status.RUNNING
        self._job = None
        if outcome.value is None:
            return self.fail(f"no free standoff pose near {self.target!r}")
        goal = outcome.value
        away = float(np.hypot(goal.x - goal.target[0], goal.y - goal.target[1]))
        if not goal.within_reach and away > self.ctx.config.facing_max_distance:
            return self._blocked(away)
        x, y, yaw = float(goal.x), float(goal.y), float(goal.yaw)
        self.goal = (x, y, yaw)
        self.face_xy = (float(goal.target[0]), float(goal.target[1]))
        self.write(keys.BASE_GOAL, se2(x, y, yaw))
        self.log("base_goal", goal=[x, y, yaw], faces=list(self.face_xy))
        self._move = BaseMove(self, self.goal, self.affordances, tolerance=self.ctx.config.goal_tolerance_xy)
        self.phase = "drive"
        return Status.RUNNING

    def _blocked(self, away: float) -> Status:
        """The only free pose facing the target is `away` m from it: wait (stopped, looking)
        for a nearer one, then fail; stopping far off is not arriving."""
        cfg, now = self.ctx.config, self.ctx.clock.now()
        if self._blocked_since is None:
            self._blocked_since = now
            self.log("standoff_blocked", distance=away)
        waited = now - self._blocked_since
        if waited >= cfg.blocked_patience:
            return self.fail(
                f"no free pose within reach of {self.target!r}: the nearest free pose facing it is "
                f"{away:.1f} m from it (waited {waited:.0f} s for the way to clear)"
            )
        self.ctx.base.stop()
        self._retry_at = now + cfg.replan_period
        self.phase = "wait"
        return Status.RUNNING

    def _face(self) -> Status:
        assert self.cluster is not None and self.goal is not None
        T = self.ctx.T_map_base()
        error = facing_error(T, self.face_xy)
        distance = float(np.hypot(T[0, 3] - self.goal[0], T[1, 3] - self.goal[1]))
        if distance > self.ctx.config.goal_tolerance_xy:
            self._move = BaseMove(self, self.goal, self.affordances, tolerance=self.ctx.config.goal_tolerance_xy)
            self.phase = "drive"
            return Status.RUNNING
        if abs(error) <= 0.5 * self.ctx.config.goal_tolerance_yaw:
            self.ctx.base.stop()
            if self.ctx.base.commanded_velocity() == (0.0, 0.0, 0.0):
                return self._succeed(T, error, distance)
        if self.elapsed() > 600.0:
            return self.fail("could not face the target")
        wz = float(np.clip(1.5 * error, -self.turn_rate, self.turn_rate))
        if abs(wz) < 0.1:
            wz = math.copysign(0.1, error)
        self.ctx.base.set_velocity(0.0, 0.0, wz)
        return Status.RUNNING

    def _succeed(self, T: np.ndarray, error: float, distance: float) -> Status:
        if distance > self.ctx.config.goal_tolerance_xy or abs(error) > self.ctx.config.goal_tolerance_yaw:
            return Status.RUNNING
        self.write(keys.RECEPTACLE_CLUSTER, self.cluster)
        self.log("arrived", distance=distance, facing_error=error)
        return Status.SUCCESS


# -- the mission step ---------------------------------------------------------------------------


class NavigateToParams(StepParams):
    """Go to a standoff pose facing the receptacle `target`, keeping off `avoid` regions."""

    target: Text
    avoid: TextList = Field(default_factory=list, max_length=16)
    negatives: TextList = Field(default_factory=list, max_length=16)


def _recoveries(p: NavigateToParams, ctx: RobotContext) -> list:
    from skills.explore import Explore
    from skills.recoveries import BackUp, RefreshMap

    return [
        RefreshMap(ctx, name="Replan"),
        BackUp(ctx, distance=0.3, name="BackUpAndRetry"),
        Explore(ctx, until=[p.target], timeout=30.0, name="ReExplore"),
    ]


def _stale() -> tuple[str, ...]:
    from skills.explore import STALE_AFTER_MOVING

    return STALE_AFTER_MOVING


NAVIGATE_TO = register(
    SkillSpec(
        name="navigate_to",
        params=NavigateToParams,
        build=lambda p, ctx: NavigateTo(ctx, target=p.target, avoid=p.avoid, negatives=p.negatives),
        timeout=180.0,
        recoveries=_recoveries,
        writes=(keys.RECEPTACLE_CLUSTER, keys.BASE_GOAL, keys.BASE_PATH),
        clears=_stale(),
        goal=lambda p: {"target": p.target, "avoid": tuple(p.avoid)},
        from_task=lambda task: {"target": task.place, "avoid": list(task.avoid)} if task.place else None,
        summary="go to a standoff facing the receptacle `target`, keeping off `avoid`",
    )
)
