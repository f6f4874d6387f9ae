"""`Gripper`: command the Z1's gripper to an opening and wait until it settled.

The value (rad, [-pi/2, 0], negative is open; a `Source`, resolved when the action starts) is
commanded on the first tick; SUCCESS `settle` s later (default `gripper_settle`). What the jaws
closed on is for the skill to judge from `ArmHandle.gripper()` (position and load) afterwards.
"""

from __future__ import annotations

from py_trees.common import Status

from skills.base import Action, Source
from skills.context import RobotContext


class Gripper(Action):
    """Open or close the gripper to `value` rad and wait `settle` s."""

    uses_arm = True

    def __init__(self, ctx: RobotContext, value: Source, settle: float | None = None, name: str = "Gripper") -> None:
        super().__init__(name, ctx)
        self.value = self.source(value)
        self.settle = settle

    def on_start(self) -> None:
        self._until: float | None = None

    def step(self) -> Status:
        now = self.ctx.clock.now()
        if self._until is None:
            value = self.resolve(self.value)
            if value is None:
                return self.fail(f"{self.name}: no gripper value")
            self.ctx.arm.set_gripper(float(value))
            self.commanded = float(value)
            self._until = now + (self.settle if self.settle is not None else self.ctx.config.gripper_settle)
            return Status.RUNNING
        return Status.SUCCESS if now >= self._until else Status.RUNNING
