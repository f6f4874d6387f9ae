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

import dataclasses
import math
import threading

import numpy as np
from py_trees.common import Status
from pydantic import Field

from drivers.camera import RGBDFrame
from skills import keys
from skills.arm_moves import ArmMove
from skills.base import Skill, SkillFailure
from skills.base_moves import ctx_planners
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams


def without_gripper(frame: RGBDFrame, min_depth: float) -> RGBDFrame:
    """The frame with depth nearer than `min_depth` m marked invalid: in the wrist camera that
    is the gripper's own jaws, which must not enter the map (the arm would collide with them)."""
    depth = np.where(frame.depth < min_depth, 0.0, frame.depth).astype(np.float32)
    return dataclasses.replace(frame, depth=depth)


def view_azimuths(views: int, spread: float = 1.0) -> list[float]:
    """`views` azimuths (rad, relative to the robot-to-object direction) over [-spread/2, spread/2]."""
    if views == 1:
        return [0.0]
    return [float(a) for a in np.linspace(-spread / 2.0, spread / 2.0, views)]


class WristMultiview(Skill):
    """Gather `views` wrist-camera frames of the object."""

    reads = (keys.OBJECT_CLUSTER,)
    writes = (keys.VIEWS_DONE, keys.OBJECT_CLUSTER)
    uses_arm = True

    def __init__(self, ctx: RobotContext, views: int = 3, name: str = "WristMultiview") -> None:
        super().__init__(name, ctx)
        if views < 1:
            raise ValueError(f"{name}: views must be >= 1, got {views}")
        self.views = views

    def on_start(self) -> None:
        self.azimuths = view_azimuths(self.views)
        self.done_views = 0
        self.skipped: list[str] = []
        self._move: ArmMove | None = None
        self._settle_until: float | None = None

    def step(self) -> Status:
        if self.ctx.wrist_camera is None:
            return self.fail("no wrist camera on this robot")
        cluster = self.read(keys.OBJECT_CLUSTER)
        if cluster is None:
            return self.fail("no object cluster on the blackboard: run search_object first")
        if self._move is None:
            if not self.azimuths:
                return self._finish()
            self._start_view(np.asarray(cluster.centroid, dtype=np.float64), self.azimuths.pop(0))
        try:
            arrived = self._move.poll()  # type: ignore[union-attr]
        except SkillFailure as error:
            self.skipped.append(str(error))
            self.log("view_skipped", reason=str(error))
            self._move = None
            return Status.RUNNING
        if not arrived:
            return Status.RUNNING
        now = self.ctx.clock.now()
        if self._settle_until is None:
            self._settle_until = now + 0.2  # let the arm stop swinging before the exposure
        if now < self._settle_until:
            return Status.RUNNING
        if not self.integrate(without_gripper(self.ctx.wrist_camera.capture(), self.ctx.config.wrist_self_depth)):
            self.skipped.append("wrist frame rejected")
            self._move, self._settle_until = None, None
            return Status.RUNNING
        self.done_views += 1
        self.log("wrist_view", index=self.done_views)
        self._move, self._settle_until = None, None
        return Status.RUNNING

    def _start_view(self, centroid: np.ndarray, azimuth: float) -> None:
        planners = ctx_planners(self.ctx)
        T_map_base, q0 = self.ctx.T_map_base(), self.ctx.arm.q()
        distance, elevation = self.ctx.config.view_distance, self.ctx.config.view_elevation

        def plan(cancel: threading.Event):
            # the configured view first, then lower and farther ones the arm may reach instead
            reasons = []
            for d, el in (
                (distance, elevation),
                (distance, 0.5 * elevation),
                (distance + 0.08, 0.5 * elevation),
                (distance + 0.08, 0.2),
            ):
                try:
                    return planners.arm_look_at(T_map_base, q0, centroid, d, el, azimuth, cancel)
                except SkillFailure as error:
                    reasons.append(str(error))
            raise SkillFailure(reasons[0])

        self._move = ArmMove(self, f"view {math.degrees(azimuth):+.0f} deg", plan)

    def _finish(self) -> Status:
        self.write(keys.VIEWS_DONE, self.done_views)
        needed = math.ceil(self.views / 2)
        if self.done_views < needed:
            return self.fail(
                f"only {self.done_views} of {self.views} wrist views reachable ({'; '.join(self.skipped)})"
            )
        self._refresh_object()
        self.log("multiview_done", views=self.done_views)
        return Status.SUCCESS

    def _refresh_object(self) -> None:
        """Re-locate the object now that the map holds the fine wrist views: the head camera's
        cluster (a few coarse points, perhaps half on the receptacle's top) is replaced by the
        cluster nearest it within `same_object_radius`, if perception has one."""
        old = self.read(keys.OBJECT_CLUSTER)
        if old is None or not old.label:
            return
        cfg = self.ctx.config
        best, best_d = None, cfg.same_object_radius
        for cluster in self.ctx.perception.locate(old.label, None):
            d = float(np.linalg.norm(np.asarray(cluster.centroid) - np.asarray(old.centroid)))
            if cluster.score >= cfg.min_cluster_score and d <= best_d:
                best, best_d = cluster, d
        if best is not None:
            self.write(keys.OBJECT_CLUSTER, best)
            self.log(
                "object_refined", centroid=[float(v) for v in best.centroid], n_points=int(best.n_points), moved=best_d
            )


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
