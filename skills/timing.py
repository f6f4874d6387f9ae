"""A timeout decorator on the run's clock.

`py_trees.decorators.Timeout` reads `time.monotonic()`, which is wrong in lock-step simulation
(simulated time runs faster than the wall). `ClockTimeout` reads the `Clock` in the context.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from drivers.clock import Clock


class ClockTimeout(py_trees.decorators.Decorator):
    """FAILURE (child stopped) once the child has run `duration` s on `clock` without finishing."""

    def __init__(
        self, child: py_trees.behaviour.Behaviour, duration: float, clock: Clock, name: str | None = None
    ) -> None:
        if not duration > 0:
            raise ValueError(f"ClockTimeout({child.name}): duration must be > 0 s, got {duration}")
        super().__init__(name=name or f"Timeout({duration:g}s)", child=child)
        self.duration = duration
        self.clock = clock
        self._deadline = 0.0
        self.failure_reason: str | None = None

    def initialise(self) -> None:
        self._deadline = self.clock.now() + self.duration
        self.failure_reason = None

    def update(self) -> Status:
        if self.decorated.status in (Status.SUCCESS, Status.FAILURE):
            self.failure_reason = getattr(self.decorated, "failure_reason", None)
            self.feedback_message = self.decorated.feedback_message
            return self.decorated.status
        if self.clock.now() >= self._deadline:
            self.failure_reason = f"{self.decorated.name}: timed out after {self.duration:g} s"
            self.feedback_message = self.failure_reason
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        return self.decorated.status
