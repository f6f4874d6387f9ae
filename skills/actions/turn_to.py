"""`TurnTo`: turn the base in place to a yaw, to face a point, or by an angle.

The one turn-in-place controller of the skills (NavigateTo's final facing, SearchObject's
viewpoints, Explore's first look around, the LookAround recovery):

- `yaw=` (map, rad) or `face=` (a map point, x y m: the heading to it is recomputed every tick
  from where the base stands): proportional, `wz = clip(gain * error, +-max_rate)` and at least
  `min_rate` rad/s (the B1 does not turn slower), SUCCESS once `|error| <= tolerance` rad with
  zero velocity commanded;
- `by=` (rad, sign is the direction): a constant `max_rate` turn, SUCCESS once odometry shows
  the angle turned.

`look=True` integrates a head frame every `head_frame_period` while turning. `timeout` (s) fails
a turn that does not get there ("could not turn"); `hold` is called every tick and a returned
reason fails the turn (NavigateTo: the base drifted off its goal while turning). Goals are
`Source`s resolved when the turn starts.

A turn in place sweeps the 1.0 x 0.5 m body through a disc of radius 0.56 m, which the path
planner's checks never see. Before turning, the map's points that answer "person" are looked
up (`person_in_sweep`); one within `TURN_CLEARANCE` of the base's centre refuses the turn
("a person 0.62 m from the base: not turning in place"). The evaluation's robot turned its
look-around into a visitor standing beside it in the lab (four contacts in one trial).
"""

from __future__ import annotations

import math
import threading
from typing import Callable

import numpy as np
from py_trees.common import Status

from drivers.transforms import yaw_of
from skills.base import Action, Source
from skills.context import RobotContext
from skills.worker import Work

#: m: a person's map point nearer the base's centre than this (horizontally) refuses a turn in
#: place: the body's swept radius, hypot(0.5, 0.25) = 0.56 m, and 0.2 m to spare.
TURN_CLEARANCE = 0.76
#: The texts that are people (NavigateTo's always-lethal ones), the score a point needs, and how
#: many such points make a person rather than a stray voxel.
PERSON_TEXTS = ("person",)
PERSON_SCORE = 0.5
PERSON_MIN_POINTS = 5
#: m above the floor: points in this band are bodies, not the floor or the ceiling.
PERSON_BAND = (0.1, 2.0)


def person_in_sweep(
    points: np.ndarray,
    scores: np.ndarray,
    xy: tuple[float, float],
    clearance: float = TURN_CLEARANCE,
    min_score: float = PERSON_SCORE,
    min_points: int = PERSON_MIN_POINTS,
) -> float | None:
    """The horizontal distance (m) from `xy` to the nearest of the map `points` (N, 3) scoring
    `min_score` or more within `clearance`, when at least `min_points` such points are there;
    else None (no person in the way of a turn in place)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(pts) == 0:
        return None
    d = np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1])
    near = (s >= min_score) & (d <= clearance) & (pts[:, 2] >= PERSON_BAND[0]) & (pts[:, 2] <= PERSON_BAND[1])
    return float(d[near].min()) if int(near.sum()) >= min_points else None


def heading_error(yaw_goal: float, yaw: float) -> float:
    """Signed yaw error (rad) in (-pi, pi]."""
    return math.remainder(yaw_goal - yaw, math.tau)


def turn_rate(error: float, gain: float, max_rate: float, min_rate: float) -> float:
    """The proportional turn rate (rad/s) for `error` rad, clipped to `max_rate`, at least `min_rate`."""
    wz = float(np.clip(gain * error, -max_rate, max_rate))
    return wz if abs(wz) >= min_rate else math.copysign(min_rate, error)


class TurnTo(Action):
    """Turn in place: to `yaw`, to `face` a point, or `by` an angle (exactly one of them)."""

    uses_base = True

    def __init__(
        self,
        ctx: RobotContext,
        yaw: Source = None,
        face: Source = None,
        by: Source = None,
        tolerance: Source = 0.05,
        max_rate: float = 0.5,
        min_rate: float = 0.1,
        gain: float = 1.5,
        look: bool = False,
        timeout: float | Callable[[float], float] | None = None,
        hold: Callable[[], str | None] | None = None,
        name: str = "TurnTo",
        check_people: bool = True,
    ) -> None:
        super().__init__(name, ctx)
        if sum(v is not None for v in (yaw, face, by)) != 1:
            raise ValueError(f"{name}: give exactly one of yaw, face, by")
        if max_rate <= 0 or min_rate < 0:
            raise ValueError(f"{name}: max_rate must be > 0 and min_rate >= 0, got {max_rate}, {min_rate}")
        self.yaw, self.face, self.by = self.source(yaw), self.source(face), self.source(by)
        self.tolerance_source = tolerance
        self.max_rate, self.min_rate, self.gain = max_rate, min_rate, gain
        self.look, self.timeout, self.hold = look, timeout, hold
        self.check_people = check_people

    def on_start(self) -> None:
        self.tolerance = float(self.resolve(self.tolerance_source))
        self.goal_yaw: float | None = None
        self.face_xy: tuple[float, float] | None = None
        self.angle: float | None = None
        if self.yaw is not None:
            self.goal_yaw = math.remainder(float(self.resolve(self.yaw)), math.tau)
        elif self.face is not None:
            point = self.resolve(self.face)
            self.face_xy = (float(point[0]), float(point[1]))
        else:
            self.angle = float(self.resolve(self.by))
        self._turned = 0.0
        self._last_yaw = yaw_of(self.ctx.T_map_base())
        self._last_frame = -math.inf
        self.error = 0.0
        self._people = self.start_job("people_near", self._people_near()) if self.check_people else None

    def _people_near(self) -> Work[float | None]:
        """The job: how near the base (m) a person's map points are, if inside the swept disc."""
        T, perception = self.ctx.T_map_base(), self.ctx.perception
        xy = (float(T[0, 3]), float(T[1, 3]))

        def work(cancel: threading.Event) -> float | None:
            found = perception.query(list(PERSON_TEXTS))
            return person_in_sweep(found.points, found.scores, xy)

        return work

    def step(self) -> Status:
        if self._people is not None:
            outcome = self.job_result(self._people)
            if outcome is None:
                return Status.RUNNING  # nothing commanded until the way round is known clear
            self._people = None
            if outcome.value is not None:
                self.log("turn_refused", person_m=round(outcome.value, 2))
                return self.fail(
                    f"a person {outcome.value:.2f} m from the base: not turning in place "
                    f"(the body sweeps {TURN_CLEARANCE:.2f} m)"
                )
        if self.hold is not None:
            why = self.hold()
            if why:
                return self.fail(why)
        if self.look:
            now = self.ctx.clock.now()
            if now - self._last_frame >= self.ctx.config.head_frame_period:
                self._last_frame = now
                self.integrate(self.ctx.head_camera.capture())
        T = self.ctx.T_map_base()
        if self.angle is not None:
            return self._turn_by(yaw_of(T))
        self.error = heading_error(self._goal(T), yaw_of(T))
        if abs(self.error) <= self.tolerance:
            self.ctx.base.stop()
            return Status.SUCCESS
        if self._late():
            return self.fail(f"could not turn: {self.error:+.2f} rad still to go")
        self.ctx.base.set_velocity(0.0, 0.0, turn_rate(self.error, self.gain, self.max_rate, self.min_rate))
        return Status.RUNNING

    def _goal(self, T: np.ndarray) -> float:
        if self.goal_yaw is not None:
            return self.goal_yaw
        assert self.face_xy is not None
        return math.atan2(self.face_xy[1] - T[1, 3], self.face_xy[0] - T[0, 3])

    def _turn_by(self, yaw: float) -> Status:
        assert self.angle is not None
        self._turned += math.remainder(yaw - self._last_yaw, math.tau)
        self._last_yaw = yaw
        if abs(self._turned) >= abs(self.angle):
            self.ctx.base.stop()
            return Status.SUCCESS
        if self._late():
            return self.fail(f"could not turn: {self._turned:.2f} of {self.angle:.2f} rad")
        self.ctx.base.set_velocity(0.0, 0.0, math.copysign(self.max_rate, self.angle))
        return Status.RUNNING

    def _late(self) -> bool:
        if self.timeout is None:
            return False
        budget = self.timeout(abs(self.angle or 0.0)) if callable(self.timeout) else self.timeout
        return self.elapsed() > budget
