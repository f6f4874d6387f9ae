"""Explore: frontier exploration until the mission's targets are seen, or the area is covered.

Each `head_frame_period` the head frame is integrated and every target not yet seen is located;
a target counts as seen when its best cluster scores at least `min_cluster_score` (or where a
`pick` given to it says so: SearchObject's recovery wants a receptacle other than those searched). Meanwhile the
base drives to the next-best frontier of the grid (motion's frontier exploration), replanning as
the map grows. Before the first frontier it turns a full circle in place when it has targets to
find (a camera looking ahead makes the room's door the best frontier, while what is asked for
may stand behind it) or when no frontier is known yet (facing a wall at the start); a turn
refused beside a person is skipped. When no frontier is left it waits `RETRY_WAIT` s and
looks again, abandoned ones included (a person in a doorway blocks the way only while there),
up to `FRONTIER_RETRIES` times. SUCCESS when all targets are seen (or, with no targets, when no
frontier is left); FAILURE when the time budget runs out or no frontier is left with targets
still unseen.

Reads: –. Writes: SEEN_TARGETS (text -> Cluster), BASE_PATH.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import py_trees
from py_trees.common import Status
from pydantic import Field

from perception.types import Cluster
from skills import keys
from skills.actions import DriveTo, Perceive, TurnTo
from skills.actions.flow import Again, OnFailure, only_if
from skills.base import Action, Do, SkillFailure, SkillTree
from skills.context import RobotContext, planners_for
from skills.registry import register
from skills.spec import SkillSpec, StepParams, TextList

SPIN_RATE = 0.5  # rad/s, turning in place to seed an empty map
#: How close the base must get to a frontier goal, m.
FRONTIER_TOLERANCE = 0.4
FRONTIER_RETRIES = 3
"""Times exploration looks for frontiers again, abandoned ones included, when none is left,
before it says it has covered all it can reach (a FINAL failure: no recovery explores again)."""
RETRY_WAIT = 3.0
"""s waited before looking again. Why: a person standing in a doorway is lethal in the map while
there; the path through it was blocked, the frontiers beyond were abandoned or out of the
search's reach, and the robot said it had explored everything reachable 40 s into a trial
whose table stood in the next room (seed 1, `procedural:83863`)."""


@dataclass
class _Search:
    """What Explore knows in this run: targets seen, frontiers left behind, what to do next."""

    seen: dict[str, Cluster] = field(default_factory=dict)
    last_look: float = -math.inf
    abandoned: list[tuple[float, float]] = field(default_factory=list)
    visited: list[tuple[float, float]] = field(default_factory=list)
    goal: tuple[float, ...] | None = None
    home: tuple[float, float] | None = None  # map xy where the exploring began
    spin: bool = False
    spun: bool = False
    covered: bool = False
    retries: int = 0  # times it looked for frontiers again, none being left
    wait_until: float = -math.inf  # run-clock s before which the next frontier is not picked
    goals_tried: int = 0


class _WatchForTargets(Action):
    """Every `head_frame_period`: integrate a head frame and locate (a job) each target not yet
    seen; SUCCESS once all are (never, without targets)."""

    def __init__(self, ctx: RobotContext, explore: "Explore") -> None:
        super().__init__("WatchForTargets", ctx)
        self.explore = explore

    def on_start(self) -> None:
        self._job: Any = None

    def step(self) -> Status:
        explore, state = self.explore, self.explore.search
        if self._job is None:
            now = self.ctx.clock.now()
            if now - state.last_look < self.ctx.config.head_frame_period:
                return Status.RUNNING
            state.last_look = now
            self.integrate(self.ctx.head_camera.capture())
            perception, unseen, negatives = self.ctx.perception, explore.unseen(), explore.negatives

            def locate(cancel: threading.Event) -> list[tuple[str, list[Cluster]]]:
                return [(text, perception.locate(text, negatives)) for text in unseen]

            self._job = self.start_job("locate_targets", locate)
        outcome = self.job_result(self._job)
        if outcome is None:
            return Status.RUNNING
        self._job = None
        for text, clusters in outcome.value:
            found = explore.pick(text, clusters)
            if found is not None:
                state.seen[text] = found
                self.log("target_seen", text=text, centroid=[float(v) for v in found.centroid])
        if explore.until and len(state.seen) == len(explore.until):
            self.ctx.base.stop()
            explore.write(keys.SEEN_TARGETS, dict(state.seen))
            explore.log("explore_done", seen=sorted(state.seen))
            return Status.SUCCESS
        return Status.RUNNING


class Explore(SkillTree):
    """Frontier exploration with a simulated-time budget, s.

    In parallel: watch for the targets (head frames, locate) | the budget | roam: again and
    again, wait (before looking again for frontiers) -> Perceive (the next frontier, a job) ->
    TurnTo a full circle the first time, when there are targets or no frontier is known yet ->
    DriveTo it (a frontier it cannot reach is abandoned, not a failure).
    """

    def __init__(
        self,
        ctx: RobotContext,
        until: Sequence[str] = (),
        timeout: float = 120.0,
        negatives: Sequence[str] = (),
        name: str = "Explore",
        pick: Callable[[str, list[Cluster]], Cluster | None] | None = None,
    ) -> None:
        if timeout <= 0:
            raise ValueError(f"{name}: timeout must be > 0 s, got {timeout}")
        self.until = list(until)
        self._pick = pick
        self.timeout = timeout
        self.negatives = list(negatives) or None
        self.search = _Search()
        drive = py_trees.composites.Sequence(
            "GoToFrontier",
            memory=True,
            children=[
                OnFailure(
                    DriveTo(
                        ctx,
                        lambda: self.search.goal,
                        None,
                        tolerance=FRONTIER_TOLERANCE,
                        publish_path=True,
                        name="DriveToFrontier",
                    ),
                    self._abandon,
                    name="DriveOrAbandon",
                ),
                Do("Visited", ctx, self._visited),
            ],
        )
        roam = Again(
            py_trees.composites.Sequence(
                "NextFrontier",
                memory=True,
                children=[
                    Do("WaitToRetry", ctx, self._waited),
                    Perceive(ctx, self._frontier_work, on_result=self._frontier_found, name="PickFrontier"),
                    only_if(
                        lambda: self.search.spin,
                        # a turn refused (a person beside the body) leaves the frontiers to find it
                        py_trees.decorators.FailureIsSuccess(
                            "SpinOrGoOn", TurnTo(ctx, by=2.0 * math.pi, max_rate=SPIN_RATE, name="SpinInPlace")
                        ),
                        name="IfLookRound",
                    ),
                    only_if(lambda: self.search.goal is not None, drive, name="IfFrontier"),
                ],
            ),
            when=lambda status: status == Status.SUCCESS and not self.search.covered,
            name="Roam",
        )
        parallel = py_trees.composites.Parallel(
            "ExploreUntilSeen",
            policy=py_trees.common.ParallelPolicy.SuccessOnOne(),
            children=[_WatchForTargets(ctx, self), Do("Budget", ctx, self._budget), roam],
        )
        super().__init__(
            name,
            ctx,
            parallel,
            writes=(keys.SEEN_TARGETS, keys.BASE_PATH),
            uses_base=True,
            on_start=self._reset,
        )

    @property
    def seen(self) -> dict[str, Cluster]:
        """Targets seen so far in this run: text -> its best cluster."""
        return self.search.seen

    def _reset(self) -> None:
        self.search = _Search()

    def pick(self, text: str, clusters: list[Cluster]) -> Cluster | None:
        """The cluster that makes `text` seen (the best, if it scores `min_cluster_score`), or
        None; `pick` given to the constructor decides instead (e.g. only one away from those
        searched already)."""
        if self._pick is not None:
            return self._pick(text, clusters)
        if clusters and clusters[0].score >= self.ctx.config.min_cluster_score:
            return clusters[0]
        return None

    def unseen(self) -> list[str]:
        return [t for t in self.until if t not in self.search.seen]

    def _budget(self) -> Status:
        if self.until and len(self.search.seen) == len(self.until):
            return Status.RUNNING  # seen this tick: the watch succeeds, the budget is not spent
        if self.elapsed() > self.timeout:
            raise SkillFailure(
                f"explore timed out after {self.timeout:g} s; not seen: {', '.join(self.unseen()) or '-'}"
            )
        return Status.RUNNING

    def _frontier_work(self) -> Any:
        """The job: motion's next frontier on a fresh grid, skipping those left behind."""
        state = self.search
        state.goal, state.spin = None, False
        grid_of, planners = self.ctx.perception.grid, planners_for(self.ctx)
        xy = self.ctx.T_map_base()[:2, 3]
        if state.home is None:
            state.home = (float(xy[0]), float(xy[1]))
        exclude, home = list(state.abandoned) + list(state.visited), state.home

        def pick(cancel: threading.Event) -> Any:
            return planners.next_frontier(grid_of(None), (float(xy[0]), float(xy[1])), exclude, cancel, home)

        return pick

    def _frontier_found(self, goal: Any) -> Status:
        """Drive to the frontier; first, with targets to find or no frontier known yet, look
        round in place; none left: done (or failed)."""
        state = self.search
        if self.until and not self.unseen():
            return Status.SUCCESS  # seen this tick: the watch ends the exploring
        if not state.spun and (goal is None or self.until):
            # Look round before driving anywhere. With nothing known free at the edge of the
            # map (facing a wall at the start) there is nowhere to drive to. With targets to
            # find, the frontier that wins on one frame's map is most often the room's door:
            # a camera looking ahead sees the room's far side as known and the opening onto
            # unseen floor beyond the door as the largest frontier, while the furniture asked
            # for stands beside or behind the robot. The robot then explored the floor outside
            # for its whole budget (three of the procedural trials at seeds 0-2).
            state.spun, state.spin = True, True
            self.log("explore_spin", reason="no frontier known yet" if goal is None else "look round first")
            return Status.SUCCESS
        if goal is None and state.retries < FRONTIER_RETRIES:
            state.retries += 1
            self.log("frontier_retry", abandoned=len(state.abandoned), wait_s=RETRY_WAIT)
            state.visited = [v for v in state.visited if v not in state.abandoned]  # Visited follows an abandon
            state.abandoned.clear()
            state.wait_until = self.ctx.clock.now() + RETRY_WAIT
            self.ctx.base.stop()
            return Status.SUCCESS
        if goal is None:
            self.ctx.base.stop()
            if self.until:
                raise SkillFailure(f"explored everything reachable; not seen: {', '.join(self.unseen())}")
            self.write(keys.SEEN_TARGETS, dict(state.seen))
            self.log("explore_done", seen=[], covered=True)
            state.covered = True
            return Status.SUCCESS
        state.goals_tried += 1
        self.log("frontier", goal=[float(goal[0]), float(goal[1])])
        state.goal = tuple(goal)
        return Status.SUCCESS

    def _waited(self) -> Status:
        """RUNNING until the wait before looking for frontiers again is over."""
        return Status.SUCCESS if self.ctx.clock.now() >= self.search.wait_until else Status.RUNNING

    def _abandon(self, reason: str) -> None:
        """An unreachable frontier: note it and pick another."""
        self.log("frontier_abandoned", reason=reason)
        assert self.search.goal is not None
        self.search.abandoned.append((float(self.search.goal[0]), float(self.search.goal[1])))

    def _visited(self) -> Status:
        # A frontier still there once the robot stands at it cannot be seen from there (under
        # the camera, behind an edge): do not pick it again.
        assert self.search.goal is not None
        self.search.visited.append((float(self.search.goal[0]), float(self.search.goal[1])))
        return Status.SUCCESS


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
