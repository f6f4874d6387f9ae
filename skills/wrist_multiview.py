"""WristMultiview: look at the object with the wrist camera from several poses.

For each of `views` azimuths spread over 1 rad of the side facing the robot, the gripper is placed
`view_distance` m from the object's centroid at `view_elevation` above it, its approach axis (and
so the wrist camera) pointing at the centroid: IK, an OMPL plan and a ruckig trajectory (motion's
`arm_look_at`), streamed with `Z1Arm.follow`. At each pose the wrist frame is integrated; the
perception service keeps wrist frames at its fine resolution. A view that cannot be reached is
skipped; success needs at least half of the views. Then the object is located again, and its
cluster (nearest the old one) replaced by the one the fine views give.

Reads: OBJECT_CLUSTER. Writes: VIEWS_DONE, OBJECT_CLUSTER.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status
from pydantic import Field

from skills import keys
from skills.actions import ArmTo, Look, LookAt, Perceive, Stand, stance_for, would_move
from skills.actions.flow import OnFailure, only_if
from skills.actions.look import without_gripper
from skills.base import Do, SkillFailure, SkillTree
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams

__all__ = ["WristMultiview", "view_azimuths", "without_gripper"]

#: Seconds the arm is left to stop swinging before the wrist frame is taken.
SETTLE = 0.2


def view_azimuths(views: int, spread: float = 1.0) -> list[float]:
    """`views` azimuths (rad, relative to the robot-to-object direction) over [-spread/2, spread/2]."""
    if views == 1:
        return [0.0]
    return [float(a) for a in np.linspace(-spread / 2.0, spread / 2.0, views)]


class WristMultiview(SkillTree):
    """Gather `views` wrist-camera frames of the object.

    Per view: ArmTo (the configured view, then lower and farther ones: the first that plans)
    -> Look (wrist, after settling); a view that cannot be reached or whose frame is rejected
    is skipped. Skipped views are tried again with the body at the object's stance (Stand),
    when that is another height. Then at least half of them must be in, and the object is
    re-located (Perceive).
    """

    def __init__(self, ctx: RobotContext, views: int = 3, name: str = "WristMultiview") -> None:
        if views < 1:
            raise ValueError(f"{name}: views must be >= 1, got {views}")
        self.views = views
        self.azimuths = view_azimuths(views)
        self.done_views = 0
        self.skipped: dict[int, str] = {}  # view index -> why it was skipped
        view_nodes = [self._view(ctx, k, azimuth) for k, azimuth in enumerate(self.azimuths)]
        retry_nodes = [
            only_if(lambda k=k: k in self.skipped, self._view(ctx, k, azimuth, again=True), name=f"IfSkipped{k + 1}")
            for k, azimuth in enumerate(self.azimuths)
        ]
        # least body motion first: the views from where the body stands, the ones the arm did
        # not reach again from the object's stance (a counter top above the shoulder)
        restand = py_trees.composites.Sequence(
            "FromTheStance",
            memory=True,
            children=[
                Stand(ctx, lambda: stance_for(self.read(keys.OBJECT_CLUSTER)), name="StandForObject"),
                py_trees.composites.Sequence("ViewsAgain", memory=True, children=retry_nodes),
            ],
        )
        sequence = py_trees.composites.Sequence(
            "Multiview",
            memory=True,
            children=[
                Do("HaveObject", ctx, self._have_object),
                py_trees.composites.Sequence("Views", memory=True, children=view_nodes),
                only_if(self._stance_would_help, restand, name="IfViewsSkipped"),
                Do("EnoughViews", ctx, self._enough),
                Perceive(ctx, self._relocate, on_result=self._refine, name="RefineObject"),
            ],
        )
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.OBJECT_CLUSTER,),
            writes=(keys.VIEWS_DONE, keys.OBJECT_CLUSTER),
            uses_arm=True,
            on_start=self._reset,
        )

    def _reset(self) -> None:
        self.done_views = 0
        self.skipped = {}

    def _stance_would_help(self) -> bool:
        """Some view was skipped and the object's stance is another body height."""
        cluster = self.read(keys.OBJECT_CLUSTER)
        if not self.skipped or cluster is None:
            return False
        return would_move(self.ctx, stance_for(cluster))

    def _view(self, ctx: RobotContext, k: int, azimuth: float, again: bool = False) -> py_trees.behaviour.Behaviour:
        def goals() -> list[LookAt]:
            centroid = np.asarray(self.read(keys.OBJECT_CLUSTER).centroid, dtype=np.float64)
            d, el = ctx.config.view_distance, ctx.config.view_elevation
            return [
                LookAt(centroid, dist, elev, azimuth)
                for dist, elev in ((d, el), (d, 0.5 * el), (d + 0.08, 0.5 * el), (d + 0.08, 0.2))
            ]

        def counted() -> Status:
            self.done_views += 1
            self.skipped.pop(k, None)
            self.log("wrist_view", index=self.done_views)
            return Status.SUCCESS

        tag = f"{k + 1}Again" if again else f"{k + 1}"
        view = py_trees.composites.Sequence(
            f"View{tag}",
            memory=True,
            children=[
                ArmTo(ctx, goals, what=f"view {math.degrees(azimuth):+.0f} deg", name=f"ArmToView{tag}"),
                Look(ctx, camera="wrist", settle=SETTLE, require=True, name=f"LookWrist{tag}"),
                Do(f"Count{tag}", ctx, counted),
            ],
        )
        return OnFailure(view, lambda reason: self._skip(k, reason), name=f"View{tag}OrSkip")

    def _skip(self, k: int, reason: str) -> None:
        self.skipped[k] = reason
        self.log("view_skipped", reason=reason)

    def _have_object(self) -> Status:
        if self.ctx.wrist_camera is None:
            raise SkillFailure("no wrist camera on this robot")
        if self.read(keys.OBJECT_CLUSTER) is None:
            raise SkillFailure("no object cluster on the blackboard: run search_object first")
        return Status.SUCCESS

    def _enough(self) -> Status:
        self.write(keys.VIEWS_DONE, self.done_views)
        needed = math.ceil(self.views / 2)
        if self.done_views < needed:
            raise SkillFailure(
                f"only {self.done_views} of {self.views} wrist views reachable ({'; '.join(self.skipped.values())})"
            )
        return Status.SUCCESS

    def _relocate(self) -> Any:
        """The job re-locating the object now that the map holds the fine wrist views."""
        old, perception = self.read(keys.OBJECT_CLUSTER), self.ctx.perception

        def locate(cancel: threading.Event) -> Any:
            if old is None or not old.label:
                return old, []
            return old, perception.locate(old.label, None)

        return locate

    def _refine(self, result: Any) -> Status:
        """The head camera's cluster (a few coarse points, perhaps half on the receptacle's top)
        is replaced by the cluster nearest it within `same_object_radius`, if perception has one."""
        old, clusters = result
        cfg = self.ctx.config
        best, best_d = None, cfg.same_object_radius
        for cluster in clusters:
            d = float(np.linalg.norm(np.asarray(cluster.centroid) - np.asarray(old.centroid)))
            if cluster.score >= cfg.min_cluster_score and d <= best_d:
                best, best_d = cluster, d
        if best is not None:
            self.write(keys.OBJECT_CLUSTER, best)
            self.log(
                "object_refined", centroid=[float(v) for v in best.centroid], n_points=int(best.n_points), moved=best_d
            )
        self.log("multiview_done", views=self.done_views)
        return Status.SUCCESS


# -- the mission step ---------------------------------------------------------------------------


class WristMultiviewParams(StepParams):
    """View the located object with the wrist camera from `views` poses."""

    views: int = Field(3, ge=1, le=12)


WRIST_MULTIVIEW = register(
    SkillSpec(
        name="wrist_multiview",
        params=WristMultiviewParams,
        build=lambda p, ctx: WristMultiview(ctx, views=p.views),
        timeout=90.0,
        reads=(keys.OBJECT_CLUSTER,),
        writes=(keys.VIEWS_DONE,),
        from_task=lambda task: {} if task.intent == "grasp" and task.part else None,
        summary="view the located object with the wrist camera from `views` poses",
    )
)
