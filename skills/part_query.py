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
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
import py_trees
from py_trees.common import Status
from pydantic import Field

from motion.grasp import SIDE_TILTS, STEEP_TILTS, azimuth_of, side_approach
from motion.planners import PlanningError
from motion.stance import stances_to_try
from perception.types import Cluster
from skills import keys
from skills.actions import DriveTo, Perceive
from skills.actions.flow import only_if
from skills.actions.stand import headroom
from skills.base import Do, SkillFailure, SkillTree
from skills.context import RobotContext, planners_for
from skills.registry import register
from skills.spec import SkillSpec, StepParams, Text, TextList

PART_EPS = 0.01  # m, the paper's DBSCAN eps for parts
APPROACHES = (None, np.array([0.0, 0.0, -1.0]))  # motion's choice, then top-down
AZIMUTH_OFFSETS = (0.5, -0.5, 1.0, -1.0)
"""rad: side approaches turned this far off the robot's bearing to the part, tried from where the
base stands once nothing from straight ahead is reachable."""
#: Tolerance of the base's step to a grasp standoff, m.
REPOSITION_TOLERANCE = 0.12


@dataclass
class _Found:
    """What a grasp-planning job found: the part (None: not found), the plan, why it is not
    reachable from here (None: it is)."""

    target: Cluster | None = None
    plan: Any = None
    unreachable: str | None = None


class PartQuery(SkillTree):
    """Locate `part` on the object (or use its centroid) and plan a reachable grasp.

    Perceive (part query + grasp candidates, one job) -> only if no candidate is reachable from
    here: Perceive (a base pose achieving the first one's approach) -> DriveTo -> Perceive (plan
    again) -> commit the plan (or fail with why it is not reachable).
    """

    def __init__(
        self, ctx: RobotContext, part: str | None = None, negatives: Sequence[str] = (), name: str = "PartQuery"
    ) -> None:
        self.part = part
        self.negatives = list(negatives) or None
        self.found = _Found()
        self.repositioned = False
        self.reposition_goal: tuple[float, float, float] | None = None
        self.reposition_approach: np.ndarray | None = None  # what the grasp standoff was chosen for
        reposition = py_trees.composites.Sequence(
            "Reposition",
            memory=True,
            children=[
                Perceive(ctx, self._standoff_job, on_result=self._standoff_found, name="GraspStandoff"),
                DriveTo(
                    ctx,
                    lambda: self.reposition_goal,
                    tolerance=REPOSITION_TOLERANCE,
                    publish_path=True,
                    name="DriveToGraspStandoff",
                ),
                Perceive(ctx, self._plan_job, on_result=self._planned, name="PlanGraspAgain"),
            ],
        )
        sequence = py_trees.composites.Sequence(
            "QueryAndPlan",
            memory=True,
            children=[
                Do("HaveObject", ctx, self._have_object),
                Perceive(ctx, self._plan_job, on_result=self._planned, name="PlanGrasp"),
                only_if(lambda: self.found.unreachable is not None, reposition, name="IfUnreachable"),
                Do("CommitGrasp", ctx, self._commit),
            ],
        )
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.OBJECT_CLUSTER,),
            writes=(keys.PART_CLUSTER, keys.GRASP_PLAN, keys.BASE_PATH),
            uses_base=True,
            on_start=self._reset,
        )

    def _reset(self) -> None:
        self.found, self.repositioned, self.reposition_goal = _Found(), False, None
        self.reposition_approach = None

    def _cluster(self) -> Cluster:
        cluster = self.read(keys.OBJECT_CLUSTER)
        if cluster is None:
            raise SkillFailure("no object cluster on the blackboard: run search_object first")
        return cluster

    def _have_object(self) -> Status:
        self._cluster()
        return Status.SUCCESS

    def _what(self) -> str:
        return f"the {self.part}" if self.part else "the object"

    def _plan_job(self) -> Any:
        """The job: part query, then the grasp candidates in two passes, each candidate checked
        from the body where it stands, then raised or lowered (`motion.stance.stances_to_try`):
        first motion's choice, top-down and the side approaches from the robot's side; then the
        approach a grasp standoff was chosen for, the steep ones from the robot's side (nearly
        top-down, reaching farther), and steep and side approaches turned `AZIMUTH_OFFSETS`
        off the robot's side. The first reachable wins, and the plan keeps the stance for the
        grasp to stand at. The second pass is for reach: when the part fits none of the first
        pass's approaches, that is the answer (the width the jaws cannot close on), since a
        skewed look at a cloud too wide for the jaws can find a thinner section that is not
        there (the teddy bear, 57-63 mm, was grasped at once and refused only after a slip)."""
        cluster = self._cluster()
        perception, planners = self.ctx.perception, planners_for(self.ctx)
        part, negatives = self.part, self.negatives
        T_map_base, q0 = self.ctx.T_map_base(), self.ctx.arm.q()
        current = self.ctx.base.body_height()
        stances = stances_to_try(current, float(cluster.centroid[2]))
        chosen_for = self.reposition_approach

        def work(cancel: threading.Event) -> _Found:
            target = cluster
            if part:
                parts = perception.query_part(cluster, part, negatives, eps=PART_EPS)
                if not parts:
                    return _Found()
                target = parts[0]
            bearing = azimuth_of(np.asarray(target.centroid[:2], dtype=np.float64) - T_map_base[:2, 3])
            # the approach the geometry prefers (onto the part from outside the object), then
            # straight down (a tool lying on a bench cannot be pushed onto sideways), then from
            # the robot's side, pitched down; then turned off that side, where a tool lying
            # across the view fits the jaws only along it (the arm's yaw may still reach)
            near = [*APPROACHES, *(side_approach(bearing, t) for t in SIDE_TILTS)]
            turned = [side_approach(bearing, t) for t in STEEP_TILTS] + [
                side_approach(bearing + o, t) for o in AZIMUTH_OFFSETS for t in (*STEEP_TILTS, *SIDE_TILTS)
            ]
            heights = _distinct([headroom(perception, T_map_base, current, h) for h in stances])
            # why: the first approach's geometry failure while no plan exists; once one does,
            # the first plan's unreachability (a reach failure must not read as a geometric one)
            first, why = None, None
            for approaches in (near, [chosen_for, *turned] if chosen_for is not None else turned):
                if approaches is not near and first is None:
                    break  # the part fits no near approach: a width to refuse, not a reach to extend
                plans, refusal = self._plans(planners, target, cluster, T_map_base, q0, cancel, approaches)
                if first is None:  # the first pass: no plan yet, so a geometric refusal is why
                    why = refusal
                for height in heights:
                    T = T_map_base.copy()
                    T[2, 3] += height - current
                    for plan in plans:
                        unreachable = planners.grasp_reachable(T, q0, plan, cancel)
                        self.log(
                            "grasp_candidate",
                            approach=[float(v) for v in plan.approach],
                            pregrasp=[float(v) for v in plan.T_map_pregrasp[:3, 3]],
                            body_height=height,
                            unreachable=unreachable,
                        )
                        if unreachable is None:
                            return _Found(target, replace(plan, body_height=height), None)
                        if first is None:
                            first, why = plan, unreachable
            if first is None:
                raise SkillFailure(f"no grasp on {'the ' + part if part else 'the object'}: {why}")
            return _Found(target, first, why)

        return work

    def _plans(
        self,
        planners: Any,
        target: Cluster,
        cluster: Cluster,
        T_map_base: np.ndarray,
        q0: np.ndarray,
        cancel: threading.Event,
        approaches: Sequence[np.ndarray | None],
    ) -> tuple[list[Any], str | None]:
        """The grasp plans for `approaches` that the part's geometry allows (each refusal in
        the run log), and the first refusal's reason."""
        plans: list[Any] = []
        why = None
        for approach in approaches:
            try:
                plan = planners.grasp_plan(target, cluster, T_map_base, q0, cancel, approach=approach)
                # motion's choice may be one of the fixed approaches (top-down): check it once
                if not any(np.allclose(plan.approach, p.approach, atol=1e-6) for p in plans):
                    plans.append(plan)
            except (SkillFailure, PlanningError) as error:
                why = why if why is not None else str(error)
                self.log("grasp_refused", approach=_approach_field(approach), reason=str(error))
        return plans, why

    def _planned(self, found: _Found) -> Status:
        if found.target is None:
            raise SkillFailure(f"part not found: {self.part!r} on {self._cluster().label!r}")
        self.found = found
        return Status.SUCCESS

    def _standoff_job(self) -> Any:
        """The job: a base pose from which the arm achieves the first candidate's approach."""
        grid_of, planners = self.ctx.perception.grid, planners_for(self.ctx)
        xy, plan, standoff = self.ctx.T_map_base()[:2, 3], self.found.plan, self.ctx.config.object_standoff

        def work(cancel: threading.Event) -> Any:
            return planners.grasp_standoff(grid_of(None), plan, (float(xy[0]), float(xy[1])), standoff, cancel)

        return work

    def _standoff_found(self, goal: Any) -> Status:
        why = self.found.unreachable
        if goal is None:
            raise SkillFailure(f"no reachable grasp on {self._what()}: {why}; no base pose achieves its approach")
        approach = getattr(goal, "approach", None)
        self.log(
            "grasp_reposition",
            reason=why,
            goal=[float(goal.x), float(goal.y), float(goal.yaw)],
            approach=None if approach is None else [round(float(v), 4) for v in approach],
        )
        self.reposition_goal = (goal.x, goal.y, goal.yaw)
        self.reposition_approach = getattr(goal, "approach", None)
        self.repositioned = True
        return Status.SUCCESS

    def _commit(self) -> Status:
        found = self.found
        if found.unreachable is not None:
            raise SkillFailure(f"no reachable grasp on {self._what()}: {found.unreachable}")
        assert found.target is not None
        self.write(keys.PART_CLUSTER, found.target)
        self.write(keys.GRASP_PLAN, found.plan)
        self.log(
            "grasp_planned",
            part=self.part,
            point=[float(v) for v in found.target.centroid],
            approach=[float(v) for v in found.plan.approach],
        )
        return Status.SUCCESS


def _distinct(heights: list[float], within: float = 0.005) -> list[float]:
    """`heights` (m) in order without those within `within` of an earlier one: the measured
    height where the body stands and the nominal one it was asked for are one stance."""
    out: list[float] = []
    for h in heights:
        if all(abs(h - k) >= within for k in out):
            out.append(h)
    return out


def _approach_field(approach: Any) -> list[float] | str:
    """An approach for the run log: the unit vector (map), or "geometry's choice" for None."""
    return "geometry's choice" if approach is None else [round(float(v), 4) for v in approach]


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
