"""SearchObject: find the object on or near the receptacle.

Integrate a head frame, locate the object's text, keep clusters whose centroid lies over the
receptacle's footprint grown by `search_radius` (and not below its bottom). If none is seen, look
around: turn the base by each of `look_around_yaws` in turn, then raise the camera with the arm
(the wrist camera above the receptacle, looking down), integrating frames at each viewpoint,
before failing with "object not found". A found object out of the arm's reach from where the
base stands (NavigateTo chose a standoff for the whole receptacle) makes the base step to a
standoff for the object itself, so the arm skills that follow can reach it.

Reads: RECEPTACLE_CLUSTER. Writes: OBJECT_CLUSTER.
"""

from __future__ import annotations

import math
import threading
from typing import Sequence

import numpy as np
from py_trees.common import Status

from drivers.transforms import yaw_of
from perception.types import Cluster
from skills import keys
from skills.arm_moves import ArmMove
from skills.base import Skill, SkillFailure
from skills.base_moves import BaseMove, ctx_planners
from skills.context import RobotContext


#: Where the raised wrist camera goes, in `base_link` (m): above the front of the body, within
#: the Z1's reach from its mount (0.20, 0, 0.12): 0.5 m up and forward of it.
RAISED_CAMERA_IN_BASE = (0.40, 0.0, 0.60)


def near_receptacle(cluster: Cluster, receptacle: Cluster | None, radius: float) -> bool:
    """True if `cluster`'s centroid is over `receptacle`'s xy footprint grown by `radius` m."""
    if receptacle is None:
        return True
    c = cluster.centroid
    lo, hi = receptacle.lower, receptacle.upper
    inside_xy = lo[0] - radius <= c[0] <= hi[0] + radius and lo[1] - radius <= c[1] <= hi[1] + radius
    return bool(inside_xy and c[2] >= lo[2] - 0.05)


class SearchObject(Skill):
    """Locate `object_text` on or near the receptacle, looking around before giving up."""

    reads = (keys.RECEPTACLE_CLUSTER,)
    writes = (keys.OBJECT_CLUSTER,)
    uses_base = True
    uses_arm = True

    def __init__(
        self,
        ctx: RobotContext,
        object_text: str,
        within: str | None = None,
        negatives: Sequence[str] = (),
        name: str = "SearchObject",
        raise_camera: bool = True,
        approach: bool = True,
    ) -> None:
        super().__init__(name, ctx)
        if not object_text:
            raise ValueError(f"{name}: object text is required")
        self.object_text = object_text
        self.within = within
        self.negatives = list(negatives) or None
        self.raise_camera = raise_camera
        self.approach = approach

    def on_start(self) -> None:
        self.receptacle: Cluster | None = self.read(keys.RECEPTACLE_CLUSTER)
        self.viewpoints: list[tuple[str, float]] = [("turn", yaw) for yaw in self.ctx.config.look_around_yaws]
        if self.raise_camera and self.ctx.wrist_camera is not None:
            self.viewpoints.append(("raise", 0.0))
        self.phase = "look"
        self._turn_target = 0.0
        self._arm: ArmMove | None = None
        self._move: BaseMove | None = None
        self.object: Cluster | None = None
        self.looked_from: list[str] = []
        self._last_clusters: list[Cluster] = []

    def step(self) -> Status:
        if self.phase == "look":
            if self.receptacle is None and self.within:
                self.receptacle = self._locate_receptacle()
            found = self._look(self.ctx.head_camera)
            if found is not None:
                return self._found(found)
            return self._next_viewpoint()
        if self.phase == "turn":
            return self._turn()
        if self.phase == "approach":
            return self._approach()
        return self._raise()

    def _locate_receptacle(self) -> Cluster | None:
        clusters = self.ctx.perception.locate(self.within, None)  # type: ignore[arg-type]
        return clusters[0] if clusters else None

    def _look(self, camera, wrist: bool = False) -> Cluster | None:
        frame = camera.capture()
        if wrist:
            from skills.wrist_multiview import without_gripper

            frame = without_gripper(frame, self.ctx.config.wrist_self_depth)
        self.integrate(frame)
        clusters = self.ctx.perception.locate(self.object_text, self.negatives)
        self._last_clusters = list(clusters)
        radius = self.ctx.config.search_radius
        for cluster in clusters:
            if cluster.score >= self.ctx.config.min_cluster_score and near_receptacle(cluster, self.receptacle, radius):
                return cluster
        return None

    def _found(self, cluster: Cluster) -> Status:
        self.ctx.base.stop()
        self.write(keys.OBJECT_CLUSTER, cluster)
        self.log("object_found", text=self.object_text, centroid=[float(v) for v in cluster.centroid], views=self.looked_from)
        planners = ctx_planners(self.ctx)
        if not self.approach or planners.reachable(self.ctx.T_map_base(), cluster.centroid):
            return Status.SUCCESS
        # seen, but out of the arm's reach from here: step to a standoff for the object itself
        self.object = cluster
        xy = self.ctx.T_map_base()[:2, 3]
        grid = self.ctx.perception.grid(None)
        goal = planners.standoff_pose(grid, cluster, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None)
        if goal is None:
            return self.fail(f"{self.object_text!r} found but no standoff within the arm's reach of it")
        self.log("object_approach", goal=[float(goal.x), float(goal.y), float(goal.yaw)])
        self._move = BaseMove(self, (goal.x, goal.y, goal.yaw), None, tolerance=0.12)
        self.phase = "approach"
        return Status.RUNNING

    def _approach(self) -> Status:
        assert self._move is not None and self.object is not None
        if not self._move.poll():
            return Status.RUNNING
        if not ctx_planners(self.ctx).reachable(self.ctx.T_map_base(), self.object.centroid):
            return self.fail(f"{self.object_text!r} still out of the arm's reach after approaching it")
        # look again from here: the object's cluster gains the nearer, denser view. Keep the
        # cluster of the object approached (nearest its centroid), not whatever now ranks first:
        # a new false positive must not redirect the arm skills to a spot the base did not
        # approach.
        self._look(self.ctx.head_camera)
        same = self._same_object(self.object)
        if same is not None:
            self.write(keys.OBJECT_CLUSTER, same)
        return Status.SUCCESS

    def _same_object(self, approached: Cluster) -> Cluster | None:
        """The current cluster of `approached`: the passing cluster nearest its centroid, within
        `same_object_radius` m (None if perception no longer has it there)."""
        cfg = self.ctx.config
        best, best_d = None, cfg.same_object_radius
        for cluster in self._last_clusters:
            if cluster.score < cfg.min_cluster_score:
                continue
            d = float(np.linalg.norm(np.asarray(cluster.centroid) - np.asarray(approached.centroid)))
            if d <= best_d:
                best, best_d = cluster, d
        return best

    def _next_viewpoint(self) -> Status:
        if not self.viewpoints:
            where = f" on/near {self.within!r}" if self.within else ""
            return self.fail(f"object not found: {self.object_text!r}{where} (looked from {len(self.looked_from) + 1} viewpoints)")
        kind, yaw = self.viewpoints.pop(0)
        self.looked_from.append(kind if kind == "raise" else f"turn {yaw:+.2f}")
        if kind == "turn":
            self._turn_target = math.remainder(yaw_of(self.ctx.T_map_base()) + yaw, math.tau)
            self.phase = "turn"
        else:
            self._start_raise()
            self.phase = "raise"
        return Status.RUNNING

    def _turn(self) -> Status:
        error = math.remainder(self._turn_target - yaw_of(self.ctx.T_map_base()), math.tau)
        if abs(error) < 0.05:
            self.ctx.base.stop()
            self.phase = "look"
            return Status.RUNNING
        wz = float(np.clip(1.5 * error, -0.5, 0.5))
        self.ctx.base.set_velocity(0.0, 0.0, wz if abs(wz) > 0.1 else math.copysign(0.1, error))
        return Status.RUNNING

    def _start_raise(self) -> None:
        planners = ctx_planners(self.ctx)
        T_map_base = self.ctx.T_map_base()
        q0 = self.ctx.arm.q()
        center = self.receptacle.centroid if self.receptacle is not None else T_map_base[:3, 3] + T_map_base[:3, 0] * 0.8
        look_at = np.asarray(center, dtype=np.float64)
        # the wrist camera held high above the front of the body, looking at the receptacle
        camera_at = (T_map_base @ np.array([*RAISED_CAMERA_IN_BASE, 1.0]))[:3]

        def plan(cancel: threading.Event):
            return planners.arm_point_camera(T_map_base, q0, camera_at, look_at, cancel)

        self._arm = ArmMove(self, "raise_camera", plan)

    def _raise(self) -> Status:
        assert self._arm is not None
        try:
            if not self._arm.poll():
                return Status.RUNNING
        except SkillFailure as error:  # this viewpoint is out of reach: try the next
            self.log("viewpoint_skipped", reason=str(error))
            self.phase = "look"
            return self._next_viewpoint()
        found = self._look(self.ctx.wrist_camera, wrist=True)
        if found is not None:
            return self._found(found)
        self.phase = "look"
        return self._next_viewpoint()
