"""`Perceive`: a perception call, or any long computation, run as a job on `ctx.worker`.

`work` is a factory called when the action starts (so it snapshots the state it needs: the base
pose, the arm's joints) that returns the job's callable `fn(cancel_event) -> value`; the job runs
on the context's worker (synchronously in simulation, in a thread on hardware) and `update` only
polls it. When it is done the value is written to the blackboard `key` and/or handed to
`on_result(value)`, which may return a Status (None: SUCCESS) or raise `SkillFailure` to fail
with its message. Terminating the action cancels the job (its event is set).
"""

from __future__ import annotations

from typing import Any, Callable

from py_trees.common import Access, Status

from skills.base import Action
from skills.context import RobotContext
from skills.worker import Job, Work


class Perceive(Action):
    """Run `work()`'s callable as a job; on its result, `key` / `on_result`."""

    def __init__(
        self,
        ctx: RobotContext,
        work: Callable[[], Work[Any]],
        key: str | None = None,
        on_result: Callable[[Any], Status | None] | None = None,
        name: str = "Perceive",
    ) -> None:
        super().__init__(name, ctx)
        self.work, self.key, self.on_result = work, key, on_result
        if key is not None:
            self.bb.register_key(key, access=Access.WRITE)

    def on_start(self) -> None:
        self._job: Job[Any] | None = None
        self.value: Any = None

    def step(self) -> Status:
        if self._job is None:
            self._job = self.start_job(self.name, self.work())
        outcome = self.job_result(self._job)
        if outcome is None:
            return Status.RUNNING
        self.value = outcome.value
        if self.key is not None:
            self.write(self.key, self.value)
        if self.on_result is None:
            return Status.SUCCESS
        status = self.on_result(self.value)
        return Status.SUCCESS if status is None else status
