"""Recoveries in the Nav2 manner: bounded and escalating.

`RecoveryNode(main, recoveries)` ticks `main`; when it fails with a recoverable reason, it runs
the next recovery in the list (each one more drastic than the last: replan, back up and retry,
re-explore, ...), then retries `main` from scratch. It fails when `main` fails and no recovery is
left, or when a failure is not recoverable (safety: e-stop, driver fault, perception down), so a
mission never loops for ever and never "recovers" from a fault by moving again.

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


def is_recoverable(reason: str | None) -> bool:
    """False for safety failures, which must stop the mission rather than be retried."""
    return not (reason or "").startswith(UNRECOVERABLE_PREFIXES)


class RecoveryNode(py_trees.composites.Composite):
    """Tick `main`; on a recoverable failure, run the next recovery and retry `main`."""

    def __init__(
        self, name: str, main: py_trees.behaviour.Behaviour, recoveries: Sequence[py_trees.behaviour.Behaviour]
    ) -> None:
        super().__init__(name, [main, *recoveries])
        self.main = main
        self.recoveries = list(recoveries)
        self._next_recovery = 0
        self._active: py_trees.behaviour.Behaviour = main
        self.attempts: list[str] = []

    def initialise(self) -> None:
        self._next_recovery = 0
        self._active = self.main
        self.attempts = []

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
                    self.stop(Status.SUCCESS)
                    yield self
                    return
                reason = getattr(child, "failure_reason", None) or child.feedback_message
                if not is_recoverable(reason) or self._next_recovery >= len(self.recoveries):
                    self.feedback_message = reason or "failed"
                    self.stop(Status.FAILURE)
                    yield self
                    return
                self._active = self.recoveries[self._next_recovery]
                self._next_recovery += 1
                self.attempts.append(self._active.name)
                self.feedback_message = f"recovering from '{reason}' with {self._active.name}"
                continue
            # a recovery finished: retry main on success, escalate on failure
            if child.status == Status.SUCCESS:
                self._active = self.main  # retried from scratch on the next tick
                self.status = Status.RUNNING
                yield self
                return
            if self._next_recovery >= len(self.recoveries):
                self.feedback_message = f"recoveries exhausted ({', '.join(self.attempts)})"
                self.stop(Status.FAILURE)
                yield self
                return
            self._active = self.recoveries[self._next_recovery]
            self._next_recovery += 1
            self.attempts.append(self._active.name)

    def stop(self, new_status: Status = Status.INVALID) -> None:
        super().stop(new_status)


def with_recoveries(
    main: py_trees.behaviour.Behaviour, recoveries: Sequence[py_trees.behaviour.Behaviour]
) -> py_trees.behaviour.Behaviour:
    """`main` wrapped in a `RecoveryNode`, or `main` itself when there are no recoveries."""
    if not recoveries:
        return main
    return RecoveryNode(f"{main.name}WithRecoveries", main, recoveries)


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
