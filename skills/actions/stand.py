"""`Stand`: raise or lower the B1's body for the arm's work, and wait until it got there.

The height (m from the nominal standing height, a `Source` resolved when the action starts;
`stance_for` gives the one for a work point) is commanded on the first tick as a force-stand
(`BaseHandle.set_body_height`, which the driver clamps to the B1's +-0.16 m); SUCCESS once the
reported height is within `tolerance` of what was commanded. Before it rises, the map is asked
for headroom (`headroom`: a table top the body's nose stands under), and the body rises only
as far as that leaves `HEADROOM` (`stance_limited`). A body that stops short all the same (it
met something the map lacks) is settled `BACK_OFF` below where it stopped, so it does not
press on, and the action succeeds there, logging `stance_blocked`: the arm plans from the
reported height, and says so if the work is then out of its reach. FAILURE only when even
that height is not reached within `timeout` s. Walking (any `TurnTo`, `DriveTo`) returns the
body to nominal, so a skill stands before it plans arm motion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from drivers import b1_model
from motion.stance import body_height_for, object_body_height
from skills.base import Action, Source
from skills.context import RobotContext
from skills.worker import Work

#: s: the B1 moves its body about 0.2 m/s, so the full 0.32 m range takes under 2 s.
STAND_TIMEOUT = 4.0
#: (s, m): a body that moved less than this in that long, short of its target, has stopped.
STALL = (0.4, 0.002)
#: m: how far below (above, sinking) the point where it stopped a blocked body settles.
BACK_OFF = 0.01


#: m: map points nearer than this to the raised body's top face keep it lower.
HEADROOM = 0.04
#: m: the steps below the wanted height that `headroom` tries.
HEADROOM_STEP = 0.02
#: (x, y) half extents (m, `base_link`) round the arm's mount left out of the top face: the
#: folded arm stands there, and a wrist frame may have put its links in the map.
ARM_FOOTPRINT = ((0.20, 0.15), (0.0, 0.12))


def top_face(T_map_base: NDArray[np.float64], spacing: float = 0.1, inset: float = HEADROOM) -> NDArray[np.float64]:
    """Points (map, m) on the body's top face as it stands in `T_map_base`, `inset` m in from
    its rim and the arm's footprint left out, at most `spacing` m apart. The inset keeps a
    receptacle's edge that stands beside the nose (not over it) from counting: probes on the
    rim itself found a cart's edge 3.8 cm off the nose's corner and kept the body down."""
    hx, hy, hz = b1_model.BODY_HALF
    nx, ny = (math.ceil(2 * (h - inset) / spacing) + 1 for h in (hx, hy))
    xs, ys = np.meshgrid(np.linspace(-hx + inset, hx - inset, nx), np.linspace(-hy + inset, hy - inset, ny))
    (ax, rx), (ay, ry) = ARM_FOOTPRINT
    keep = ~((np.abs(xs - ax) <= rx) & (np.abs(ys - ay) <= ry))
    local = np.stack([xs[keep], ys[keep], np.full(int(keep.sum()), hz), np.ones(int(keep.sum()))])
    return (np.asarray(T_map_base, dtype=np.float64) @ local)[:3].T


def headroom(perception: Any, T_map_base: NDArray[np.float64], current: float, wanted: float) -> float:
    """How high (m from nominal) the body can rise towards `wanted` from `current`: the top face
    is swept up in `HEADROOM_STEP`s (finer than twice `HEADROOM`, so a 3 cm table top cannot
    pass between two), and the body stops at the last step before one with a map point within
    `HEADROOM` of it (`current` when the first is not clear). Lowering is not limited."""
    if wanted <= current + HEADROOM_STEP / 2:
        return wanted
    levels = np.append(np.arange(current + HEADROOM_STEP, wanted, HEADROOM_STEP), wanted)
    face = top_face(T_map_base)
    probes = np.concatenate([face + np.array([0.0, 0.0, level - current]) for level in levels])
    nearest = np.asarray(perception.distance(probes, HEADROOM), dtype=np.float64).reshape(len(levels), -1)
    blocked = np.flatnonzero(~np.all(nearest >= HEADROOM, axis=1))
    if not len(blocked):
        return float(wanted)
    return float(levels[blocked[0] - 1]) if blocked[0] > 0 else float(current)


#: m: a stance nearer than this to where the body stands is not worth standing for.
STANCE_STEP = 0.02


def would_move(ctx: RobotContext, height: float) -> bool:
    """Whether standing at `height` (m from nominal) would move the body from where it is."""
    return abs(height - ctx.base.body_height()) > STANCE_STEP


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
        height = self.resolve(self.height)
        self._wanted = None if height is None else float(height)
        self._room = None if self._wanted is None else self.start_job("headroom", self._headroom(self._wanted))

    def _headroom(self, wanted: float) -> Work[float]:
        """The job: how high the map lets the body rise towards `wanted`."""
        T, perception, current = self.ctx.T_map_base(), self.ctx.perception, self.ctx.base.body_height()
        return lambda cancel: headroom(perception, T, current, wanted)

    def step(self) -> Status:
        now = self.ctx.clock.now()
        reported = self.ctx.base.body_height()
        if self._since is None:
            if self._room is None:
                return self.fail(f"{self.name}: no body height")
            outcome = self.job_result(self._room)
            if outcome is None:
                return Status.RUNNING  # nothing commanded until the headroom is known
            height = float(outcome.value)
            if height < self._wanted - 1e-9:
                self.log("stance_limited", wanted=round(self._wanted, 3), height=round(height, 3))
            self.commanded = self.ctx.base.set_body_height(height)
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
