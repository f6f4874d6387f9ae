"""Small decorators for composing skills from actions (py_trees has no equivalents that keep
the failing action's reason):

- `OnFailure(child, handler)`: a recoverable failure of `child` is handed to `handler(reason)`
  (log it, note it, pick another way) and becomes SUCCESS (or what the handler returns);
  a safety failure (skills.recoveries.is_recoverable: e-stop, faults, perception down) passes
  up unchanged. "Try this; if it cannot be done, go on from here."
- `Again(child, when)`: re-run `child` from scratch (on the next tick) each time it finishes
  with a status `when(status)` accepts, up to `limit` times; otherwise pass its status up.
  Loops: frontier after frontier; wait and re-plan while the way is blocked.
- `only_if(predicate, child)`: `child` when `predicate()` holds when it is reached, else SUCCESS.
- `Choose(select, branches)`: the one branch `select()` names (a switch over a decision).
"""

from __future__ import annotations

from typing import Callable

import py_trees
from py_trees.common import Status

from skills.base import reason_below
from skills.recoveries import is_recoverable


class OnFailure(py_trees.decorators.Decorator):
    """`child`; a recoverable failure goes to `handler(reason)` (None: SUCCESS)."""

    def __init__(
        self, child: py_trees.behaviour.Behaviour, handler: Callable[[str], Status | None], name: str | None = None
    ) -> None:
        super().__init__(name=name or f"OnFailure({child.name})", child=child)
        self.handler = handler
        self.failure_reason: str | None = None

    def initialise(self) -> None:
        self.failure_reason = None

    def update(self) -> Status:
        status = self.decorated.status
        if status != Status.FAILURE:
            return status
        reason = reason_below(self.decorated) or "failed"
        if not is_recoverable(reason):
            self.failure_reason = reason
            return Status.FAILURE
        handled = self.handler(reason)
        return Status.SUCCESS if handled is None else handled


class Again(py_trees.decorators.Decorator):
    """Re-run `child` while `when(status)` says so after it finished (at most `limit` times)."""

    def __init__(
        self,
        child: py_trees.behaviour.Behaviour,
        when: Callable[[Status], bool],
        limit: int | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(name=name or f"Again({child.name})", child=child)
        self.when = when
        self.limit = limit
        self.runs = 0

    def initialise(self) -> None:
        self.runs = 0

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.RUNNING:
            return status
        if self.when(status) and (self.limit is None or self.runs < self.limit):
            self.runs += 1
            self.decorated.stop(Status.INVALID)  # from scratch on the next tick
            return Status.RUNNING
        return status


class _Skip(py_trees.behaviour.Behaviour):
    """SUCCESS when `predicate()` is false (the guarded child is not needed), else FAILURE."""

    def __init__(self, name: str, predicate: Callable[[], bool]) -> None:
        super().__init__(name)
        self.predicate = predicate

    def update(self) -> Status:
        return Status.FAILURE if self.predicate() else Status.SUCCESS


def only_if(predicate: Callable[[], bool], child: py_trees.behaviour.Behaviour, name: str | None = None):
    """`child` if `predicate()` holds when reached, else SUCCESS (a Selector over a skip test)."""
    return py_trees.composites.Selector(
        name or f"If({child.name})", memory=True, children=[_Skip(f"Skip({child.name})", predicate), child]
    )


class Choose(py_trees.composites.Composite):
    """Run the one branch `select()` names when the choice starts (a switch over what a
    decision left; all branches are children, so the tree shows them). FAILURE for a name
    with no branch."""

    def __init__(self, name: str, select: Callable[[], str], branches: dict[str, py_trees.behaviour.Behaviour]) -> None:
        super().__init__(name, list(branches.values()))
        self.select = select
        self.branches = dict(branches)
        self._active: py_trees.behaviour.Behaviour | None = None

    def tick(self):  # type: ignore[override]
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            key = self.select()
            self._active = self.branches.get(key)
            self.feedback_message = "" if self._active is not None else f"{self.name}: no branch {key!r}"
        if self._active is None:
            self.stop(Status.FAILURE)
            yield self
            return
        self.current_child = self._active
        yield from self._active.tick()
        status = self._active.status
        if status != Status.RUNNING:
            self.stop(status)
        self.status = status
        yield self
