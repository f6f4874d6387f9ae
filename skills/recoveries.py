"""Recoveries in the Nav2 manner: bounded and escalating.

`RecoveryNode(main, recoveries, retries)` is a mission step's one retry layer: it ticks `main`;
when that fails with a recoverable reason and a retry is left, it runs the next recovery in the
list (each one more drastic than the last: replan, back up and retry, re-explore, ...), then
retries `main` from scratch. It fails when `main` fails with no retry left, when a failure is
not recoverable (safety: e-stop, driver fault, perception down), or when the last recovery
fails, so a mission never loops for ever and never "recovers" from a fault by moving again.

Recovery actions are skills (they stop their motion on terminate like any other):
`RefreshMap` (integrate fresh head frames, so the retry replans on a new grid), `BackUp`
(back off a set distance the way the body has room, reverse first, checked from odometry), `LookAround` (turn in place, integrating frames:
search again from another viewpoint), `Regrasp` (open the gripper, lift clear, back off).
Re-exploring is an `Explore` skill with a short budget (built by the registry).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import py_trees
from py_trees.common import Status

from drivers.transforms import yaw_of
from perception.types import PerceptionError, SemanticGrid
from skills.actions.turn_to import TurnTo
from skills.base import Skill, SkillTree
from skills.context import RobotContext

UNRECOVERABLE_PREFIXES = (
    "emergency stop",
    "base fault",
    "arm fault",
    "driver fault",
    "perception unreachable",
    "battery low",
)


FINAL_MARKERS = (
    "explored everything reachable",
    "thick across the jaws at its narrowest",
    "only where a jaw would go below the surface",
)
"""Failures no retry can change: exploration has covered all it can reach and not seen the
target, or the part measured (by the wrist views before the plan) is too wide for the jaws, or
fits them only with a jaw below its support (a notebook lying flat). A retry (re-exploring,
re-viewing) would repeat work already done, so the step ends at once with the reason."""


def is_recoverable(reason: str | None) -> bool:
    """False for safety failures, which must stop the mission rather than be retried."""
    return not (reason or "").startswith(UNRECOVERABLE_PREFIXES)


def is_final(reason: str | None) -> bool:
    """True for a failure no retry can change (`FINAL_MARKERS`, anywhere in the reason)."""
    return any(marker in (reason or "") for marker in FINAL_MARKERS)


def failure_reason(node: py_trees.behaviour.Behaviour) -> str | None:
    """The deepest failure reason below `node` (skills set `failure_reason`), else its feedback."""
    reason = getattr(node, "failure_reason", None)
    if reason:
        return str(reason)
    for child in getattr(node, "children", []):
        if child.status == Status.FAILURE:
            found = failure_reason(child)
            if found:
                return found
    return node.feedback_message or None


class RecoveryNode(py_trees.composites.Composite):
    """A mission step's one retry layer: `main` runs at most `retries + 1` times; before each
    retry after a recoverable failure, the next recovery runs (mildest first).

    retries: extra attempts of `main`; None: one after each recovery (at least one). Retries
    beyond the recoveries' count run `main` again directly. A recovery that fails escalates to
    the next one; with none left the node fails ("recoveries exhausted"). A failure that is not
    recoverable (safety) or final (`is_final`) is never retried. `attempt` is the attempt of `main` (1, 2, ...),
    `recovered_with` the recoveries run, `failure_reason` the last failure's reason.
    """

    def __init__(
        self,
        name: str,
        main: py_trees.behaviour.Behaviour,
        recoveries: Sequence[py_trees.behaviour.Behaviour],
        retries: int | None = None,
    ) -> None:
        super().__init__(name, [main, *recoveries])
        if retries is not None and retries < 0:
            raise ValueError(f"{name}: retries must be >= 0, got {retries}")
        self.main = main
        self.recoveries = list(recoveries)
        self.retries = max(1, len(self.recoveries)) if retries is None else retries
        self._next_recovery = 0
        self._active: py_trees.behaviour.Behaviour = main
        self.attempt = 0
        self.recovered_with: list[str] = []
        self.failure_reason: str | None = None

    def initialise(self) -> None:
        self._next_recovery = 0
        self._active = self.main
        self.attempt = 1
        self.recovered_with = []
        self.failure_reason = None

    def _finish(self, status: Status, message: str) -> Status:
        self.feedback_message = message
        self.stop(status)
        return status

    def _recover_with_next(self) -> None:
        self._active = self.recoveries[self._next_recovery]
        self._next_recovery += 1
        self.recovered_with.append(self._active.name)

    def tick(self):  # type: ignore[override]
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
        while True:
            child = self._active
            self.current_child = child
            for node in child.tick():
                yield node
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if child is self.main:
                if child.status == Status.SUCCESS:
                    self.failure_reason = None
                    self._finish(Status.SUCCESS, f"succeeded on attempt {self.attempt}")
                    yield self
                    return
                reason = failure_reason(child) or "failed"
                self.failure_reason = reason
                if not is_recoverable(reason) or is_final(reason) or self.attempt > self.retries:
                    self._finish(Status.FAILURE, f"failed after {self.attempt} attempt(s): {reason}")
                    yield self
                    return
                self.attempt += 1
                child.stop(Status.INVALID)  # retried from scratch
                if self._next_recovery < len(self.recoveries):
                    self._recover_with_next()
                    self.feedback_message = f"recovering from '{reason}' with {self._active.name}"
                    continue
                self.feedback_message = f"attempt {self.attempt} of {self.retries + 1} after: {reason}"
                self.status = Status.RUNNING  # main again on the next tick
                yield self
                return
            # a recovery finished: retry main on success, escalate on failure
            if child.status == Status.SUCCESS:
                self._active = self.main  # retried from scratch on the next tick
                self.feedback_message = f"attempt {self.attempt} of {self.retries + 1} after {child.name}"
                self.status = Status.RUNNING
                yield self
                return
            if self._next_recovery >= len(self.recoveries):
                self._finish(
                    Status.FAILURE,
                    f"recoveries exhausted ({', '.join(self.recovered_with)}) after: {self.failure_reason}",
                )
                yield self
                return
            self._recover_with_next()

    def stop(self, new_status: Status = Status.INVALID) -> None:
        super().stop(new_status)


def with_recoveries(
    main: py_trees.behaviour.Behaviour,
    recoveries: Sequence[py_trees.behaviour.Behaviour],
    retries: int | None = None,
    name: str | None = None,
) -> py_trees.behaviour.Behaviour:
    """`main` in a `RecoveryNode` (named `name`, else MAINWithRecoveries), or `main` itself when
    there is nothing to retry (no recoveries and `retries` None or 0)."""
    if not recoveries and not retries:
        return main
    return RecoveryNode(name or f"{main.name}WithRecoveries", main, recoveries, retries)


class RefreshMap(Skill):
    """Integrate a few fresh head frames so that the retried skill plans on a new grid."""

    def __init__(self, ctx: RobotContext, frames: int = 2, name: str = "RefreshMap") -> None:
        super().__init__(name, ctx)
        self.frames = frames

    def on_start(self) -> None:
        self._count = 0

    def step(self) -> Status:
        self.integrate(self.ctx.head_camera.capture())
        self._count += 1
        return Status.SUCCESS if self._count >= self.frames else Status.RUNNING


class BackUp(Skill):
    """Back off `distance` m at `speed` m/s, away from what the body is stuck on: reverse if the
    B1's footprint stays clear behind (on the current grid), else forward if it is clear ahead,
    else as far as the clearer way allows; held in place (by something the map does not show),
    the other way once. Success once odometry shows the move, failure if there is no room
    either way or the base is held both ways."""

    uses_base = True

    def __init__(self, ctx: RobotContext, distance: float = 0.3, speed: float = 0.15, name: str = "BackUp") -> None:
        super().__init__(name, ctx)
        if distance <= 0 or speed <= 0:
            raise ValueError(f"{name}: distance and speed must be > 0, got {distance}, {speed}")
        self.distance = distance
        self.speed = speed

    def on_start(self) -> None:
        T = self.ctx.T_map_base()
        self._start_xy = T[:2, 3].copy()
        self._switched = False
        grid = self._grid()
        if grid is None:  # no map to look at: reverse blind, as far as asked
            self._sign, self._goal = -1.0, self.distance
        else:
            self._sign, self._goal = self._way_out(grid, float(T[0, 3]), float(T[1, 3]), yaw_of(T))
        self.log("back_off", direction="backward" if self._sign < 0 else "forward", distance=self._goal)

    def _grid(self) -> SemanticGrid | None:
        """The current grid, or None where the perception keeps no map (a bare locator) or
        cannot answer now."""
        grid_of = getattr(self.ctx.perception, "grid", None)
        if grid_of is None:
            return None
        try:
            return grid_of(None)
        except PerceptionError:
            return None

    def _way_out(self, grid: SemanticGrid, x: float, y: float, yaw: float) -> tuple[float, float]:
        """(direction, distance): the first of backward, forward along which the body stays
        clear for the whole `distance`, else the one clear for longer (poses every 5 cm; the
        start pose itself may touch what the robot is stuck on)."""
        from motion.pose_planner import footprint_clear

        steps = np.arange(0.05, self.distance + 1e-9, 0.05)
        runs = []
        for sign in (-1.0, 1.0):
            d = sign * steps
            poses = np.column_stack([x + d * math.cos(yaw), y + d * math.sin(yaw), np.full(len(d), yaw)])
            clear = footprint_clear(grid, poses)
            if clear.all():
                return sign, self.distance
            runs.append((int(np.argmin(clear)) * 0.05, sign))
        run, sign = max(runs, key=lambda r: (r[0], -r[1]))
        return sign, run

    def step(self) -> Status:
        if self._goal < 0.05:
            return self.fail("could not back up: no room behind or ahead of the body")
        moved = float(np.linalg.norm(self.ctx.T_map_base()[:2, 3] - self._start_xy))
        if moved >= self._goal:
            self.ctx.base.stop()
            return Status.SUCCESS
        if self.elapsed() > 3.0 * self._goal / self.speed + 1.0:
            return self.fail(f"could not back up: moved {moved:.2f} of {self._goal:.2f} m")
        if not self._switched and moved < 0.03 and self.elapsed() > 1.0 * self._goal / self.speed:
            # held where the map shows nothing (a wall behind the robot the camera never saw):
            # the other way, once
            self._switched, self._sign = True, -self._sign
            self._start_xy = self.ctx.T_map_base()[:2, 3].copy()
            self.log(
                "back_off", direction="backward" if self._sign < 0 else "forward", distance=self._goal, reason="held"
            )
        self.ctx.base.set_velocity(self._sign * self.speed, 0.0, 0.0)
        return Status.RUNNING


class LookAround(SkillTree):
    """Turn in place by `angle` rad (sign gives the direction) at `rate` rad/s, integrating
    head frames: a `TurnTo` by the angle, failing after 3x the time it should take, plus 1 s."""

    def __init__(self, ctx: RobotContext, angle: float = 1.0, rate: float = 0.5, name: str = "LookAround") -> None:
        if rate <= 0 or angle == 0:
            raise ValueError(f"{name}: angle must be non-zero and rate > 0, got {angle}, {rate}")
        self.angle = angle
        self.rate = rate
        turn = TurnTo(
            ctx, by=angle, max_rate=rate, look=True, timeout=lambda a: 3.0 * a / rate + 1.0, name=f"{name}:Turn"
        )
        super().__init__(name, ctx, turn, uses_base=True)
