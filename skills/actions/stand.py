"""`Stand`: raise or lower the B1's body for the arm's work, and wait until it got there.

The height (m from the nominal standing height, a `Source` resolved when the action starts;
`motion.stance.body_height_for` gives the one for a work point) is commanded on the first tick
as a force-stand (`BaseHandle.set_body_height`, which the driver clamps to the B1's +-0.16 m);
SUCCESS once the reported height is within `tolerance` of what was commanded, FAILURE after
`timeout` s without. Walking (any `TurnTo`, `DriveTo`) returns the body to nominal, so a skill
stands before it plans arm motion, which plans from the reported height (`T_map_base`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Status

from motion.stance import body_height_for
from skills.base import Action, Source
from skills.context import RobotContext

#: s: the B1 moves its body about 0.2 m/s, so the full 0.32 m range takes under 2 s.
STAND_TIMEOUT = 4.0


def stance_for(target: Any) -> float:
    """The body height (m from nominal) for working at `target`: a cluster (its centroid) or a
    map point (m). Every arm skill at one object stands at its centroid's, so what PartQuery
    planned the grasp from is what the grasp runs from."""
    point = getattr(target, "centroid", target)
    return body_height_for(float(np.asarray(point, dtype=np.float64)[2]))


class Stand(Action):
    """Stand with the body at `height` m from nominal (within `tolerance` m)."""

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

    def on_start(self) -> None:
        self._since: float | None = None

    def step(self) -> Status:
        now = self.ctx.clock.now()
        if self._since is None:
            height = self.resolve(self.height)
            if height is None:
                return self.fail(f"{self.name}: no body height")
            self.commanded = self.ctx.base.set_body_height(float(height))
            self._since = now
            self.log("stand", height=round(self.commanded, 3))
        reported = self.ctx.base.body_height()
        if abs(reported - self.commanded) <= self.tolerance:
            return Status.SUCCESS
        if now - self._since > self.timeout:
            return self.fail(
                f"body at {reported:+.3f} m from nominal after {self.timeout:.0f} s, commanded {self.commanded:+.3f} m"
            )
        return Status.RUNNING
