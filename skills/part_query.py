"""PartQuery: find the part to grasp and choose the grasp point and approach.

With a `part` ("handle"), the conditional part query runs on the object's points with a small
DBSCAN eps (1 cm, the paper's choice) and the best part cluster gives the grasp point; without
one, the grasp is object-level at the cluster's centroid (the paper's open-push-close on a
centroid). Motion's grasp geometry turns the points into a grasp plan (pre-grasp pose, approach
direction, push distance, closing, lift), which must be reachable from where the base stands.

Reads: OBJECT_CLUSTER. Writes: PART_CLUSTER, GRASP_PLAN.
"""

from __future__ import annotations

import threading
from typing import Sequence

from py_trees.common import Status

from perception.types import Cluster
from skills import keys
from skills.base import Skill
from skills.base_moves import ctx_planners
from skills.context import RobotContext

PART_EPS = 0.01  # m, the paper's DBSCAN eps for parts


class PartQuery(Skill):
    """Locate `part` on the object (or use its centroid) and plan the grasp."""

    reads = (keys.OBJECT_CLUSTER,)
    writes = (keys.PART_CLUSTER, keys.GRASP_PLAN)

    def __init__(self, ctx: RobotContext, part: str | None = None, negatives: Sequence[str] = (), name: str = "PartQuery") -> None:
        super().__init__(name, ctx)
        self.part = part
        self.negatives = list(negatives) or None

    def on_start(self) -> None:
        self._job = None

    def step(self) -> Status:
        cluster: Cluster | None = self.read(keys.OBJECT_CLUSTER)
        if cluster is None:
            return self.fail("no object cluster on the blackboard: run search_object first")
        if self._job is None:
            perception, planners = self.ctx.perception, ctx_planners(self.ctx)
            part, negatives = self.part, self.negatives
            T_map_base, q0 = self.ctx.T_map_base(), self.ctx.arm.q()

            def work(cancel: threading.Event):
                target = cluster
                if part:
                    parts = perception.query_part(cluster, part, negatives, eps=PART_EPS)
                    if not parts:
                        return None, None
                    target = parts[0]
                return target, planners.grasp_plan(target, cluster, T_map_base, q0, cancel)

            self._job = self.start_job("part_query", work)
        outcome = self.job_result(self._job)
        if outcome is None:
            return Status.RUNNING
        target, plan = outcome.value
        if target is None:
            return self.fail(f"part not found: {self.part!r} on {cluster.label!r}")
        if plan is None:
            return self.fail(f"no reachable grasp on {'the ' + self.part if self.part else 'the object'}")
        self.write(keys.PART_CLUSTER, target)
        self.write(keys.GRASP_PLAN, plan)
        self.log("grasp_planned", part=self.part, point=[float(v) for v in target.centroid])
        return Status.SUCCESS
