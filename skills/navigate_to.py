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
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import py_trees
from py_trees.common import Status
from pydantic import Field

from drivers.transforms import se2, yaw_of
from perception.types import Cluster
from skills import keys
from skills.actions import DriveTo, Look, Perceive, TurnTo
from skills.actions.flow import Again
from skills.actions.turn_to import PERSON_TEXTS
from skills.base import Do, SkillFailure, SkillTree, integrate_frame
from skills.context import RobotContext, planners_for
from skills.registry import register
from skills.spec import SkillSpec, StepParams, Text, TextList

#: Texts that are always lethal to the base planner (the people TurnTo keeps clear of).
ALWAYS_AVOID = PERSON_TEXTS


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


@dataclass
class _Way:
    """What NavigateTo has decided so far in this run."""

    cluster: Cluster | None = None
    goal: tuple[float, float, float] | None = None
    face_xy: tuple[float, float] = (0.0, 0.0)
    blocked_since: float | None = None
    retry_at: float | None = None
    blocked: bool = False
    drifted: bool = False


class NavigateTo(SkillTree):
    """Navigate to the receptacle named by `target`, staying off `avoid`.

    Look (head) -> Perceive (locate; Explore's sighting as the fallback) -> again while the way
    is blocked: [wait, look] -> Perceive (standoff pose) -> again while the base drifted off the
    goal while turning: [DriveTo the standoff -> TurnTo face the receptacle's point] -> arrived
    (checked from odometry).
    """

    def __init__(
        self,
        ctx: RobotContext,
        target: str,
        avoid: Sequence[str] = (),
        negatives: Sequence[str] = (),
        name: str = "NavigateTo",
        turn_rate: float = 0.5,
    ) -> None:
        if not target:
            raise ValueError(f"{name}: target text is required")
        self.target = target
        self.avoid = list(avoid)
        self.negatives = list(negatives) or None
        self.turn_rate = turn_rate
        self.affordances = affordance_costs(self.avoid, ctx.config.avoid_cost)
        self.way = _Way()
        cfg = ctx.config
        standoff = Again(
            py_trees.composites.Sequence(
                "Standoff",
                memory=True,
                children=[
                    Do("WaitForTheWay", ctx, self._wait_for_the_way, uses_base=True),
                    Perceive(ctx, self._standoff_job, on_result=self._standoff_found, name="ChooseStandoff"),
                ],
            ),
            when=lambda status: status == Status.FAILURE and self.way.blocked,
            name="StandoffWhenClear",
        )
        arrive = Again(
            py_trees.composites.Sequence(
                "DriveAndFace",
                memory=True,
                children=[
                    DriveTo(
                        ctx,
                        self._drive_goal,
                        self.affordances,
                        tolerance=lambda: cfg.goal_tolerance_xy,
                        publish_path=True,
                        name="DriveToStandoff",
                    ),
                    TurnTo(
                        ctx,
                        face=lambda: self.way.face_xy,
                        tolerance=lambda: 0.5 * cfg.goal_tolerance_yaw,
                        max_rate=turn_rate,
                        timeout=600.0,
                        hold=self._drifted,
                        name="FaceReceptacle",
                    ),
                ],
            ),
            when=lambda status: status == Status.FAILURE and self.way.drifted,
            name="ArriveFacing",
        )
        sequence = py_trees.composites.Sequence(
            "Navigate",
            memory=True,
            children=[
                Look(ctx, name="LookHead"),
                Perceive(ctx, self._locate_job, on_result=self._located, name="LocateTarget"),
                standoff,
                arrive,
                Do("Arrived", ctx, self._arrived),
            ],
        )
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.SEEN_TARGETS,),
            writes=(keys.RECEPTACLE_CLUSTER, keys.BASE_GOAL, keys.BASE_PATH),
            uses_base=True,
            on_start=self._reset,
        )

    def _reset(self) -> None:
        self.way = _Way()

    @property
    def cluster(self) -> Cluster | None:
        """The receptacle's cluster navigated to (map)."""
        return self.way.cluster

    @property
    def goal(self) -> tuple[float, float, float] | None:
        """The standoff (x, y m, yaw rad; map)."""
        return self.way.goal

    @property
    def face_xy(self) -> tuple[float, float]:
        """The receptacle point the standoff faces (map xy, m)."""
        return self.way.face_xy

    # -- locate --------------------------------------------------------------------------------
    def _locate_job(self) -> Any:
        perception, target, negatives = self.ctx.perception, self.target, self.negatives

        def locate(cancel: threading.Event) -> list[Cluster]:
            return perception.locate(target, negatives)

        return locate

    def _located(self, found: list[Cluster]) -> Status:
        clusters = [c for c in found if c.score >= self.ctx.config.min_cluster_score]
        if not clusters:
            hint = (self.read(keys.SEEN_TARGETS) or {}).get(self.target)
            if hint is None:
                raise SkillFailure(f"target not found: {self.target!r}")
            clusters = [hint]
        self.way.cluster = clusters[0]
        self.log(
            "target_located",
            text=self.target,
            centroid=[float(v) for v in self.way.cluster.centroid],
            score=float(self.way.cluster.score),
        )
        return Status.SUCCESS

    # -- the standoff, waiting while the way near the target is blocked -------------------------
    def _wait_for_the_way(self) -> Status:
        self.way.blocked = False  # only a blocked standoff, never a failure here, waits again
        if self.way.retry_at is None:
            return Status.SUCCESS
        if self.ctx.clock.now() < self.way.retry_at:
            return Status.RUNNING
        self.way.retry_at = None
        integrate_frame(self, self.ctx.head_camera.capture())  # has the way cleared?
        return Status.SUCCESS

    def _standoff_job(self) -> Any:
        assert self.way.cluster is not None
        grid_of, affordances = self.ctx.perception.grid, self.affordances
        xy = self.ctx.T_map_base()[:2, 3]
        planners, cluster, standoff = planners_for(self.ctx), self.way.cluster, self.ctx.config.standoff

        def choose(cancel: threading.Event) -> Any:
            return planners.standoff_pose(grid_of(affordances), cluster, (float(xy[0]), float(xy[1])), standoff, cancel)

        return choose

    def _standoff_found(self, goal: Any) -> Status:
        self.way.blocked = False
        if goal is None:
            raise SkillFailure(f"no free standoff pose near {self.target!r}")
        away = float(np.hypot(goal.x - goal.target[0], goal.y - goal.target[1]))
        if not goal.within_reach and away > self.ctx.config.facing_max_distance:
            return self._blocked(away)
        x, y, yaw = float(goal.x), float(goal.y), float(goal.yaw)
        self.way.goal = (x, y, yaw)
        self.way.face_xy = (float(goal.target[0]), float(goal.target[1]))
        self.write(keys.BASE_GOAL, se2(x, y, yaw))
        self.log("base_goal", goal=[x, y, yaw], faces=list(self.way.face_xy))
        return Status.SUCCESS

    def _blocked(self, away: float) -> Status:
        """The only free pose facing the target is `away` m from it: wait (stopped, looking)
        for a nearer one, then fail; stopping far off is not arriving."""
        cfg, now = self.ctx.config, self.ctx.clock.now()
        if self.way.blocked_since is None:
            self.way.blocked_since = now
            self.log("standoff_blocked", distance=away)
        waited = now - self.way.blocked_since
        if waited >= cfg.blocked_patience:
            raise SkillFailure(
                f"no free pose within reach of {self.target!r}: the nearest free pose facing it is "
                f"{away:.1f} m from it (waited {waited:.0f} s for the way to clear)"
            )
        self.ctx.base.stop()
        self.way.retry_at = now + cfg.replan_period
        self.way.blocked = True
        return Status.FAILURE

    # -- arriving ------------------------------------------------------------------------------
    def _drive_goal(self) -> tuple[float, float, float] | None:
        self.way.drifted = False  # only a drift while turning, never a failed drive, drives again
        return self.way.goal

    def _drifted(self) -> str | None:
        """Why the turn must give way to driving again: the base left the goal's tolerance."""
        assert self.way.goal is not None
        T = self.ctx.T_map_base()
        distance = float(np.hypot(T[0, 3] - self.way.goal[0], T[1, 3] - self.way.goal[1]))
        self.way.drifted = distance > self.ctx.config.goal_tolerance_xy
        return f"drifted {distance:.2f} m off the goal while turning" if self.way.drifted else None

    def _arrived(self) -> Status:
        assert self.way.goal is not None
        T = self.ctx.T_map_base()
        error = facing_error(T, self.way.face_xy)
        distance = float(np.hypot(T[0, 3] - self.way.goal[0], T[1, 3] - self.way.goal[1]))
        if distance > self.ctx.config.goal_tolerance_xy or abs(error) > self.ctx.config.goal_tolerance_yaw:
            raise SkillFailure(f"not at the goal: {distance:.2f} m off, facing error {error:+.2f} rad")
        self.write(keys.RECEPTACLE_CLUSTER, self.way.cluster)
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
