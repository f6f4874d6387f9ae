"""An example user-written skill: turn the base in place to face something named by text.

Shows the pattern every skill follows (skills/base.py): declare the blackboard keys and devices
it uses, do one small piece of work per tick in `step`, check success from the robot's state,
and let `Skill` handle faults, failure reasons and stopping motion on pre-emption.
Its test, `tests/skills/test_skills_user_example.py`, uses the `geff` pytest plugin.
"""

from __future__ import annotations

import math

from py_trees.common import Status

from drivers.transforms import yaw_of
from skills.base import Skill
from skills.context import RobotContext
from skills.registry import register_skill


class FaceTarget(Skill):
    """Locate `text` and turn until the base heads at it within `tolerance` rad."""

    uses_base = True  # Skill stops the base on failure and pre-emption, and checks base faults

    def __init__(self, ctx: RobotContext, text: str, tolerance: float = 0.15, name: str = "FaceTarget") -> None:
        super().__init__(name, ctx)
        self.text = text
        self.tolerance = tolerance

    def on_start(self) -> None:
        self.target_xy: tuple[float, float] | None = None

    def step(self) -> Status:
        if self.target_xy is None:
            self.ctx.perception.integrate(self.ctx.head_camera.capture())
            clusters = self.ctx.perception.locate(self.text)
            if not clusters:
                return self.fail(f"target not found: {self.text!r}")
            self.target_xy = (float(clusters[0].centroid[0]), float(clusters[0].centroid[1]))
        T = self.ctx.T_map_base()
        heading = math.atan2(self.target_xy[1] - T[1, 3], self.target_xy[0] - T[0, 3])
        error = math.remainder(heading - yaw_of(T), math.tau)
        if abs(error) <= self.tolerance:  # success from the base's reported state
            self.ctx.base.stop()
            return Status.SUCCESS
        self.ctx.base.set_velocity(0.0, 0.0, max(-0.5, min(0.5, 1.5 * error)))
        return Status.RUNNING


@register_skill("face_target", keys={"text"})
def make_face_target(params, ctx: RobotContext) -> FaceTarget:
    """Mission step `face_target: {text: ...}`."""
    return FaceTarget(ctx, text=params["text"])
