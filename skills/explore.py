"""Explore: frontier exploration until the mission's targets are seen, or the area is covered.

Each `head_frame_period` the head frame is integrated and every target not yet seen is located;
a target counts as seen when its best cluster scores at least `min_cluster_score`. Meanwhile the
base drives to the next-best frontier of the grid (motion's frontier exploration), replanning as
the map grows; when no frontier is known yet (facing a wall at the start) it first turns a full
circle in place. SUCCESS when all targets are seen (or, with no targets, when no frontier is left);
FAILURE when the time budget runs out or no frontier is left with targets still unseen.

Reads: –. Writes: SEEN_TARGETS (text -> Cluster), BASE_PATH.
"""

from __future__ import annotations

import math
import threading
from typing import Sequence

from py_trees.common import Status
from pydantic import Field

from drivers.transforms import yaw_of
from perception.types import Cluster
from skills import keys
from skills.base import Skill, SkillFailure
from skills.base_moves import BaseMove, ctx_planners
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams, TextList

SPIN_RATE = 0.5  # rad/s, turning in place to seed an empty map


class Explore(Skill):
    """Frontier exploration with a simulated-time budget, s."""

    writes = (keys.SEEN_TARGETS, keys.BASE_PATH)
    uses_base = True

    def __init__(
        self,
        ctx: RobotContext,
        until: Sequence[str] = (),
        timeout: float = 120.0,
        negatives: Sequence[str] = (),
        name: str = "Explore",
    ) -> None:
        super().__init__(name, ctx)
        if timeout <= 0:
            raise ValueError(f"{name}: timeout must be > 0 s, got {timeout}")
        self.until = list(until)
        self.timeout = timeout
        self.negatives = list(negatives) or None
        self.seen: dict[str, Cluster] = {}

    def on_start(self) -> None:
        self.seen = {}
        self._move: BaseMove | None = None
        self._frontier_job = None
        self._last_look = -float("inf")
        self._goals_tried = 0
        self._abandoned: list[tuple[float, float]] = []
        self._visited: list[tuple[float, float]] = []
        self._spun = False
        self._spin_left = 0.0
        self._last_yaw = 0.0

    def step(self) -> Status:
        now = self.ctx.clock.now()
        if now - self._last_look >= self.ctx.config.head_frame_period:
            self._last_look = now
            self.integrate(self.ctx.head_camera.capture())
            self._look_for_targets()
            if self.until and len(self.seen) == len(self.until):
                self.ctx.base.stop()
                self.write(keys.SEEN_TARGETS, dict(self.seen))
                self.log("explore_done", seen=sorted(self.seen))
                return Status.SUCCESS
        if self.elapsed() > self.timeout:
            return self.fail(
                f"explore timed out after {self.timeout:g} s; not seen: {', '.join(self._unseen()) or '-'}"
            )
        if self._spin_left > 0.0:
            return self._spin()
        if self._move is not None:
            try:
                reached = self._move.poll()
            except SkillFailure as error:  # an unreachable frontier: pick another
                self.log("frontier_abandoned", reason=str(error))
                self._abandoned.append(self._move.goal_xy)
                reached = True
            if reached:
                # A frontier still there once the robot stands at it cannot be seen from there
                # (under the camera, behind an edge): do not pick it again.
                self._visited.append(self._move.goal_xy)
                self._move = None
            return Status.RUNNING
        return self._next_frontier()

    def _next_frontier(self) -> Status:
        if self._frontier_job is None:
            grid = self.ctx.perception.grid(None)
            xy = self.ctx.T_map_base()[:2, 3]
            planners = ctx_planners(self.ctx)

            exclude = list(self._abandoned) + list(self._visited)

            def pick(cancel: threading.Event):
                return planners.next_frontier(grid, (float(xy[0]), float(xy[1])), exclude, cancel)

            self._frontier_job = self.start_job("frontier", pick)
        outcome = self.job_result(self._frontier_job)
        if outcome is None:
            return Status.RUNNING
        self._frontier_job = None
        goal = outcome.value
        if goal is None and not self._spun:
            # nothing known to be free at the edge of the map yet (e.g. facing a wall at the
            # start): turn a full circle, integrating frames, then look for frontiers again
            self._spun, self._spin_left, self._last_yaw = True, 2.0 * math.pi, yaw_of(self.ctx.T_map_base())
            self.log("explore_spin")
            return Status.RUNNING
        if goal is None:
            self.ctx.base.stop()
            if self.until:
                return self.fail(f"explored everything reachable; not seen: {', '.join(self._unseen())}")
            self.write(keys.SEEN_TARGETS, dict(self.seen))
            self.log("explore_done", seen=[], covered=True)
            return Status.SUCCESS
        self._goals_tried += 1
        self.log("frontier", goal=[float(goal[0]), float(goal[1])])
        self._move = BaseMove(self, tuple(goal), None, tolerance=0.4)
        return Status.RUNNING

    def _spin(self) -> Status:
        yaw = yaw_of(self.ctx.T_map_base())
        self._spin_left -= abs(math.remainder(yaw - self._last_yaw, math.tau))
        self._last_yaw = yaw
        if self._spin_left <= 0.0:
            self.ctx.base.stop()
            return Status.RUNNING
        self.ctx.base.set_velocity(0.0, 0.0, SPIN_RATE)
        return Status.RUNNING

    def _look_for_targets(self) -> None:
        for text in self._unseen():
            clusters = self.ctx.perception.locate(text, self.negatives)
            if clusters and clusters[0].score >= self.ctx.config.min_cluster_score:
                self.seen[text] = clusters[0]
                self.log("target_seen", text=text, centroid=[float(v) for v in clusters[0].centroid])

    def _unseen(self) -> list[str]:
        return [t for t in self.until if t not in self.seen]


# -- the mission step ---------------------------------------------------------------------------

STALE_AFTER_MOVING = (keys.OBJECT_CLUSTER, keys.PART_CLUSTER, keys.GRASP_PLAN)
"""What a base move makes stale: the arm no longer reaches what was located from elsewhere."""


class ExploreParams(StepParams):
    """Frontier exploration until every text in `until` has been seen; `timeout` is its budget, s."""

    until: TextList = Field(
        default_factory=list, max_length=16, description="texts that must be located before exploring stops"
    )
    negatives: TextList = Field(default_factory=list, max_length=16)


def _look_around(ctx: RobotContext, step: str) -> list:
    from skills.recoveries import LookAround

    return [LookAround(ctx, angle=1.2, name=f"{step}:LookLeft"), LookAround(ctx, angle=-2.4, name=f"{step}:LookRight")]


EXPLORE = register(
    SkillSpec(
        name="explore",
        params=ExploreParams,
        build=lambda p, ctx: Explore(ctx, until=p.until, timeout=p.timeout or 240.0, negatives=p.negatives),
        timeout=240.0,
        owns_timeout=True,
        recoveries=lambda p, ctx: _look_around(ctx, "explore"),
        writes=(keys.SEEN_TARGETS, keys.BASE_PATH),
        clears=STALE_AFTER_MOVING,
        from_task=lambda task: {"until": [task.place]} if task.place else None,
        summary="explore frontiers until every text in `until` has been seen",
    )
)
