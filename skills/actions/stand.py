"""`Stand`: raise or lower the B1's body for the arm's work, and wait until it got there.

The height (m from the nominal standing height, a `Source` resolved when the action starts;
`stance_for` gives the one for a work point) is commanded on the first tick as a force-stand
(`BaseHandle.set_body_height`, which the driver clamps to the B1's +-0.16 m); SUCCESS once the
reported height is within `tolerance` of what was commanded. A body that stops short (it met
something: a table top it stands under) is settled `BACK_OFF` below where it stopped, so it
does not press on, and the action succeeds there, logging `stance_blocked`: the arm plans from
the reported height, and says so if the work is then out of its reach. FAILURE only when even
that height is not reached within `timeout` s. Walking (any `TurnTo`, `DriveTo`) returns the
body to nominal, so a skill stands before it plans arm motion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees.common import Status

from motion.stance import body_height_for, object_body_height
from skills.base import Action, Source
from skills.context import RobotContext

#: s: the B1 moves its body about 0.2 m/s, so the full 0.32 m range takes under 2 s.
STAND_TIMEOUT = 4.0
#: (s, m): a body that moved less than this in that long, short of its target, has stopped.
STALL = (0.4, 0.002)
#: m: how far below (above, sinking) the point where it stopped a blocked body settles.
BACK_OFF = 0.01


def stance_for(target: Any) -> float:
    """The body height (m from nominal) for working at `target`: an object's cluster
    (`motion.stance.object_body_height` of its centroid) or a map point (m). Every arm skill at
    one object stands at its cluster's, so what PartQuery planned the grasp from is what the
    grasp runs from."""
    centroid = getattr(target, "centroid", None)
    if centroid is not None:
        return object_body_height(float(np.asarray(centroid, dtype=np.float64)[2]))
    return body_height_for(float(np.asarray(target, dtype=np.float64)[2]))


class Stand(Action):
    """Stand with the body at `height` m from nominal (within `tolerance` m), or as near as
    the space above (below) the body allows."""

    uses_base = True

    def __init__(
        self,
        ctx: RobotContext,
        height: Source,
        tolerance: float = 0.005,
        timeout: float = STAND_TIMEOUT,
        name: str = "Stand",
    ) -> None:
        super().__init__(name, ctx)
        self.height = self.source(height)
        self.tolerance = tolerance
        self.timeout = timeout
        self.commanded: float | None = None
        self.blocked = False

    def on_start(self) -> None:
        self._since: float | None = None
        self._mark: tuple[float, float] = (-math.inf, 0.0)  # (time, height) progress is measured from
        self.blocked = False

    def step(self) -> Status:
        now = self.ctx.clock.now()
        reported = self.ctx.base.body_height()
        if self._since is None:
            height = self.resolve(self.height)
            if height is None:
                return self.fail(f"{self.name}: no body height")
            self.commanded = self.ctx.base.set_body_height(float(height))
            self._since, self._mark = now, (now, reported)
            self.log("stand", height=round(self.commanded, 3))
        assert self.commanded is not None
        if abs(reported - self.commanded) <= self.tolerance:
            return Status.SUCCESS
        if now - self._since > self.timeout:
            return self.fail(
                f"body at {reported:+.3f} m from nominal after {self.timeout:.0f} s, commanded {self.commanded:+.3f} m"
            )
        if abs(reported - self._mark[1]) > STALL[1]:
            self._mark = (now, reported)
        elif now - self._mark[0] >= STALL[0] and not self.blocked:
            self._settle_short(reported)
        return Status.RUNNING

    def _settle_short(self, reported: float) -> None:
        assert self.commanded is not None
        direction = 1.0 if self.commanded > reported else -1.0
        wanted = self.commanded
        self.commanded = self.ctx.base.set_body_height(reported - direction * BACK_OFF)
        self.blocked = True
        self.log("stance_blocked", wanted=round(wanted, 3), stopped=round(reported, 3), height=round(self.commanded, 3))
