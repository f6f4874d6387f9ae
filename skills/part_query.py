"""PartQuery: find the part to grasp and choose the grasp point and approach.

With a `part` ("handle"), the conditional part query runs on the object's points with a small
DBSCAN eps (1 cm, the paper's choice) and the best part cluster gives the grasp point; without
one, the grasp is object-level at the cluster's centroid (the paper's open-push-close on a
centroid). Motion's grasp geometry turns the points into a grasp plan (pre-grasp pose, approach
direction, push distance, opening, lift). The plan must be reachable: if the arm cannot reach
it from where the base stands (a mug's handle pointing away), the base moves to a standoff from
which the arm achieves that approach, and the grasp is planned again from there.

Reads: OBJECT_CLUSTER. Writes: PART_CLUSTER, GRASP_PLAN.
"""

from __future__ import annotations

import threading
from typing import Sequence

import numpy as np
from py_trees.common import Status
from pydantic import Field

from perception.types import Cluster
from skills import keys
from skills.base import Skill, SkillFailure
from skills.base_moves import BaseMove, ctx_planners
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams, Text, TextList

PART_EPS = 0.01  # m, the paper's DBSCAN eps for parts
APPROACHES = (None, np.array([0.0, 0.0, -1.0]))  # motion's choice, then top-down
TILTS = (0.8, 0.5)  # rad below horizontal: then from the robot's side, pitched down


class PartQuery(Skill):
    """Locate `part` on the object (or use its centroid) and plan a reachable grasp."""

    reads = (keys.OBJECT_CLUSTER,)
    writes = (keys.PART_CLUSTER, keys.GRASP_PLAN, keys.BASE_PATH)
    uses_base = True

    def __init__(
        self, ctx: RobotContext, part: str | None = None, negatives: Sequence[str] = (), name: str = "PartQuery"
    ) -> None:
        super().__init__(name, ctx)
        self.part = part
        self.negatives = list(negatives) or None

    def on_start(self) -> None:
        self._job = None
        self._move: BaseMove | None = None
        self.repositioned = False

    def step(self) -> Status:
        cluster: Cluster | None = self.read(keys.OBJECT_CLUSTER)
        if cluster is None:
            return self.fail("no object cluster on the blackboard: run search_object first")
        if self._move is not None:
            if not self._move.poll():
                return Status.RUNNING
            self._move, self._job, self.repositioned = None, None, True
        if self._job is None:
            self._job = self.start_job("part_query", self._work(cluster))
        outcome = self.job_result(self._job)
        if outcome is None:
            return Status.RUNNING
        target, plan, unreachable = outcome.value
        if target is None:
            return self.fail(f"part not found: {self.part!r} on {cluster.label!r}")
        what = f"the {self.part}" if self.part else "the object"
        if unreachable is not None:
            if self.repositioned:
                return self.fail(f"no reachable grasp on {what}: {unreachable}")
            return self._reposition(plan, what, unreachable)
        self.write(keys.PART_CLUSTER, target)
        self.write(keys.GRASP_PLAN, plan)
        self.log(
            "grasp_planned",
            part=self.part,
            point=[float(v) for v in target.centroid],
            approach=[float(v) for v in plan.approach],
        )
        return Status.SUCCESS

    def _work(self, cluster: Cluster):
        perception, planners = self.ctx.perception, ctx_planners(self.ctx)
        part, negatives = self.part, self.negatives
        T_map_base, q0 = self.ctx.T_map_base(), self.ctx.arm.q()

        def work(cancel: threading.Event):
            target = cluster
            if part:
                parts = perception.query_part(cluster, part, negatives, eps=PART_EPS)
                if not parts:
                    return None, None, None
                target = parts[0]
            # the approach the geometry prefers (onto the part from outside the object), then
            # straight down (a tool lying on a bench cannot be pushed onto sideways)
            first, why = None, None
            toward = np.asarray(target.centroid[:2], dtype=np.float64) - T_map_base[:2, 3]
            toward = toward / (np.linalg.norm(toward) or 1.0)
            tilted = [np.array([toward[0] * np.cos(a), toward[1] * np.cos(a), -np.sin(a)]) for a in TILTS]
            for approach in (*APPROACHES, *tilted):
                try:
                    plan = planners.grasp_plan(target, cluster, T_map_base, q0, cancel, approach=approach)
                except SkillFailure as error:
                    why = why or str(error)
                    continue
                unreachable = planners.grasp_reachable(T_map_base, q0, plan, cancel)
                self.log(
                    "grasp_candidate",
                    approach=[float(v) for v in plan.approach],
                    pregrasp=[float(v) for v in plan.T_map_pregrasp[:3, 3]],
                    unreachable=unreachable,
                )
                if unreachable is None:
                    return target, plan, None
                first, why = first or plan, why or unreachable
            if first is None:
                raise SkillFailure(f"no grasp on {'the ' + part if part else 'the object'}: {why}")
            return target, first, why

        return work

    def _reposition(self, plan, what: str, why: str) -> Status:
        xy = self.ctx.T_map_base()[:2, 3]
        grid = self.ctx.perception.grid(None)
        goal = ctx_planners(self.ctx).grasp_standoff(
            grid, plan, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None
        )
        if goal is None:
            return self.fail(f"no reachable grasp on {what}: {why}; no base pose achieves its approach")
        self.log("grasp_reposition", reason=why, goal=[float(goal.x), float(goal.y), float(goal.yaw)])
        self._move = BaseMove(self, (goal.x, goal.y, goal.yaw), None, tolerance=0.12)
        return Status.RUNNING


# -- the mission step ---------------------------------------------------------------------------


class PartQueryParams(StepParams):
    """Conditional part query on the located object's points; plans the grasp there.
    Without `part`, plans an object-level grasp at the object's centroid."""

    part: Text | None = None
    negatives: TextList = Field(default_factory=list, max_length=16)


PART_QUERY = register(
    SkillSpec(
        name="part_query",
        params=PartQueryParams,
        build=lambda p, ctx: PartQuery(ctx, part=p.part, negatives=p.negatives),
        timeout=30.0,
        reads=(keys.OBJECT_CLUSTER,),
        writes=(keys.PART_CLUSTER, keys.GRASP_PLAN, keys.BASE_PATH),
        goal=lambda p: {"part": p.part} if p.part else {},
        from_task=lambda task: {"part": task.part} if task.intent == "grasp" and task.part else None,
        summary="find `part` within the located object and plan the grasp there",
    )
)
