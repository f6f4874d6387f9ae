"""Safety guards that sit above the skills.

`SafetyGuard` is a condition ticked before the guarded subtree on every tick (a sequence without
memory). It fails, stopping the base and arm at once and recording the reason, on:

- emergency stop (`ctx.health.estop`, set by a button, the runner's Ctrl-C, a test),
- a driver fault of the base or the arm (stale state, motor error, disconnection, damping),
- battery below `config.battery_low_soc`,
- perception unreachable (a skill saw `PerceptionUnavailable`, or the service's `ping`, where it
  has one, raised).

Because the guard fails inside a memory-less sequence, py_trees stops the running skill below it
in the same tick (its `terminate` cancels planning and stops motion as well).
"""

from __future__ import annotations

from typing import Callable

import py_trees
from py_trees.common import Access, Status

from perception.types import PerceptionError
from skills import keys
from skills.context import RobotContext


class SafetyGuard(py_trees.behaviour.Behaviour):
    """SUCCESS while it is safe to go on; FAILURE (motion stopped) with the reason otherwise."""

    def __init__(self, ctx: RobotContext, name: str = "SafetyGuard", ping_period: float = 2.0) -> None:
        super().__init__(name)
        self.ctx = ctx
        self.ping_period = ping_period
        self._last_ping = -float("inf")
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(keys.FAILURE, access=Access.WRITE)
        self.checks: list[tuple[str, Callable[[], str | None]]] = [
            ("estop", self._estop),
            ("base", self._base_fault),
            ("arm", self._arm_fault),
            ("battery", self._battery),
            ("perception", self._perception),
        ]

    def update(self) -> Status:
        for _name, check in self.checks:
            reason = check()
            if reason is not None:
                self.ctx.stop_motion(reason)
                self.feedback_message = reason
                self.bb.set(keys.FAILURE, {"skill": self.name, "reason": reason}, overwrite=True)
                self.ctx.log("guard_failure", {"reason": reason, "t": self.ctx.clock.now()})
                return Status.FAILURE
        return Status.SUCCESS

    def _estop(self) -> str | None:
        return "emergency stop" if self.ctx.health.estop.is_set() else None

    def _base_fault(self) -> str | None:
        fault = self.ctx.base.fault()
        return f"base fault: {fault}" if fault else None

    def _arm_fault(self) -> str | None:
        fault = self.ctx.arm.fault()
        return f"arm fault: {fault}" if fault else None

    def _battery(self) -> str | None:
        soc = self.ctx.base.battery_soc()
        if soc is not None and soc < self.ctx.config.battery_low_soc:
            return f"battery low: {soc:.0f} % < {self.ctx.config.battery_low_soc:.0f} %"
        return None

    def _perception(self) -> str | None:
        if self.ctx.health.perception_error:
            return f"perception unreachable: {self.ctx.health.perception_error}"
        ping = getattr(self.ctx.perception, "ping", None)
        now = self.ctx.clock.now()
        if callable(ping) and now - self._last_ping >= self.ping_period:
            self._last_ping = now
            try:
                ping()
            except PerceptionError as error:
                self.ctx.health.perception_error = str(error)
                return f"perception unreachable: {error}"
        return None


def guarded(
    child: py_trees.behaviour.Behaviour, ctx: RobotContext, name: str = "Guarded"
) -> py_trees.composites.Sequence:
    """`child` below a `SafetyGuard`, re-checked on every tick."""
    return py_trees.composites.Sequence(name, memory=False, children=[SafetyGuard(ctx), child])
