"""`Look`: integrate frames from the head or wrist camera into the map.

`frames` frames, one per tick (several frames of one viewpoint, so one noisy frame of a small
object does not decide), after waiting `settle` s (an arm that just stopped still swings). The
camera's pose is wherever the robot holds it: turn the base (`TurnTo`) or move the arm (`ArmTo`)
first. Wrist frames have depth nearer than `wrist_self_depth` (the gripper's own jaws) removed.
A frame perception rejects (nothing valid in view) is logged as `frame_rejected` and skipped; with
`require=True` it fails the look ("wrist frame rejected"). An unreachable perception service
fails (`perception unreachable: ...`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from py_trees.common import Status

from drivers.camera import RGBDFrame
from skills.base import Action
from skills.context import RobotContext


def without_gripper(frame: RGBDFrame, min_depth: float) -> RGBDFrame:
    """The frame with depth nearer than `min_depth` m marked invalid: in the wrist camera that
    is the gripper's own jaws, which must not enter the map (the arm would collide with them)."""
    depth = np.where(frame.depth < min_depth, 0.0, frame.depth).astype(np.float32)
    return dataclasses.replace(frame, depth=depth)


class Look(Action):
    """Integrate `frames` frames from `camera` ("head" or "wrist"), one per tick."""

    def __init__(
        self,
        ctx: RobotContext,
        camera: str = "head",
        frames: int = 1,
        settle: float = 0.0,
        require: bool = False,
        name: str = "Look",
    ) -> None:
        super().__init__(name, ctx)
        if camera not in ("head", "wrist"):
            raise ValueError(f"{name}: camera must be 'head' or 'wrist', got {camera!r}")
        if frames < 1 or settle < 0:
            raise ValueError(f"{name}: frames must be >= 1 and settle >= 0, got {frames}, {settle}")
        self.camera, self.frames, self.settle, self.require = camera, frames, settle, require

    def on_start(self) -> None:
        self.integrated = 0
        self._count = 0
        self._settle_until = self.ctx.clock.now() + self.settle

    def step(self) -> Status:
        if self.ctx.clock.now() < self._settle_until:
            return Status.RUNNING
        if self.camera == "wrist":
            if self.ctx.wrist_camera is None:
                return self.fail("no wrist camera on this robot")
            frame = without_gripper(self.ctx.wrist_camera.capture(), self.ctx.config.wrist_self_depth)
        else:
            frame = self.ctx.head_camera.capture()
        if self.integrate(frame):
            self.integrated += 1
        elif self.require:
            return self.fail(f"{self.camera} frame rejected")
        self._count += 1
        return Status.SUCCESS if self._count >= self.frames else Status.RUNNING
