"""An example user-written skill, as its own package: turn the base in place to face something
named by text.

Shows the pattern every skill follows (skills/base.py): declare the blackboard keys and devices
it uses, do one small piece of work per tick in `step`, check success from the robot's state,
and let `Skill` handle faults, failure reasons and stopping motion on pre-emption. And how a
skill becomes a mission step: one `SkillSpec` (params model, default timeout, what it asks of
the judge), registered when the module is imported, by the `geff.skills` entry point in
pyproject.toml or a mission's `plugins:`. Its tests: tests/skills/test_skills_user_example.py
(the `geff` pytest plugin's mocked robot) and tests/executive/test_executive_plugins.py (from a
mission file, outside the project's tree).
"""

from __future__ import annotations

import math

from py_trees.common import Status

from drivers.transforms import yaw_of
from skills.base import Skill
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams, Text

LOOK_PERIOD = 0.5  # s between head-camera frames while searching
SEARCH_RATE = 0.4  # rad/s, turning in place to bring the target into view


class FaceTarget(Skill):
    """Locate `text` (turning in place until it is seen) and turn until the base heads at it
    within `tolerance` rad."""

    uses_base = True  # Skill stops the base on failure and pre-emption, and checks base faults

    def __init__(self, ctx: RobotContext, text: str, tolerance: float = 0.15, name: str = "FaceTarget") -> None:
        super().__init__(name, ctx)
        self.text = text
        self.tolerance = tolerance

    def on_start(self) -> None:
        self.target_xy: tuple[float, float] | None = None
        self._last_look = -math.inf
        self._turned = 0.0
        self._last_yaw: float | None = None

    def step(self) -> Status:
        if self.target_xy is None:
            return self._search()
        T = self.ctx.T_map_base()
        heading = math.atan2(self.target_xy[1] - T[1, 3], self.target_xy[0] - T[0, 3])
        error = math.remainder(heading - yaw_of(T), math.tau)
        if abs(error) <= self.tolerance:  # success from the base's reported state
            self.ctx.base.stop()
            return Status.SUCCESS
        self.ctx.base.set_velocity(0.0, 0.0, max(-0.5, min(0.5, 1.5 * error)))
        return Status.RUNNING

    def _search(self) -> Status:
        """Look every LOOK_PERIOD s while turning; fail after a full turn without seeing it."""
        yaw = yaw_of(self.ctx.T_map_base())
        if self._last_yaw is not None:
            self._turned += abs(math.remainder(yaw - self._last_yaw, math.tau))
        self._last_yaw = yaw
        now = self.ctx.clock.now()
        if now - self._last_look >= LOOK_PERIOD:
            self._last_look = now
            self.ctx.perception.integrate(self.ctx.head_camera.capture())
            clusters = self.ctx.perception.locate(self.text)
            if clusters:
                self.target_xy = (float(clusters[0].centroid[0]), float(clusters[0].centroid[1]))
                return Status.RUNNING
        if self._turned >= math.tau:
            return self.fail(f"target not found: {self.text!r} (looked all round)")
        self.ctx.base.set_velocity(0.0, 0.0, SEARCH_RATE)
        return Status.RUNNING


class FaceTargetParams(StepParams):
    """`face_target: {text: ...}`: what to face."""

    text: Text


FACE_TARGET = register(
    SkillSpec(
        name="face_target",
        params=FaceTargetParams,
        build=lambda p, ctx: FaceTarget(ctx, text=p.text),
        timeout=60.0,
        goal=lambda p: {"face": p.text},  # the simulator judges: does the base face it at the end?
        summary="turn in place to face the thing named by `text`",
    )
)
