"""SearchObject: find the object on or near the receptacle.

At each viewpoint a few head frames are integrated (`LOOK_FRAMES`, so one noisy frame of a small
object does not decide), then the object's text is located; a cluster counts if it scores at
least `min_cluster_score` and its centroid lies over the receptacle's footprint grown by
`search_radius` (and not below its bottom). The receptacle is re-located at every look: the
cluster NavigateTo left on the blackboard was seen from afar and may be one fragment of a table
top, and its fragments nearby are merged into one footprint (`receptacle_footprint`).

Viewpoints, in order, until the object is seen:

1. where the base stands, first turned to face the receptacle if it is not in front;
2. the look-around turns, `look_around_yaws` (cumulative, as configured) measured from the
   direction that faces the receptacle, so a search retried after a recovery turned the robot
   still looks at the receptacle and to either side of it;
3. a closer look at a weak hint: points near the receptacle that answer the text at
   `HINT_SCORE` or more but too few or too weak to make a cluster (a thin screwdriver seen at a
   grazing angle covers less than one teacher patch from the standoff): the base steps to a
   standoff for that spot and looks again (at most `MAX_HINTS` spots, each once);
4. the wrist camera raised over the receptacle, looking down at it (motion's `arm_look_at`,
   several distances and elevations tried): a sweep of its top in cells `SWEEP_SPACING` m wide
   (the cells its located points cover), nearest first, each cell the arm can look at from
   where the base stands (within `SWEEP_RANGE`); then, for the cells left (a long bench), the
   base walks to a standoff facing the nearest one and looks there, head first
   (`MAX_SWEEP_WALKS` walks). The wrist camera's 5 mm voxels see what the head camera's 3 cm
   ones miss: a marker or a screwdriver lying flat.

Then, if the map holds another receptacle that answers `within` (three carts in a room: the
one navigation chose may not be the one the object is on), the base walks to a standoff for
the nearest one not yet searched and the viewpoints start again there (`MAX_RECEPTACLES` in
all). Then it fails with "object not found", leaving the receptacles searched in
`SEARCHED_RECEPTACLES` for the step's `AnotherReceptacle` recovery (explore until one nobody has
searched shows up; the retried search starts there, walking to it first). A found object out of the arm's reach from where the
base stands makes the base step to a standoff for the object itself (one from which the arm
reaches it; among several instances the best one in reach from here is taken first); there it
looks again (the cluster gains the nearer, denser view) and checks the reach with the refreshed
cluster, creeping `NUDGE` straight towards the object while it is still just out of reach
and nothing is in front of the body (`REACH_MARGIN` past its centroid is what counts as in
reach; where the base can get no closer, reach of the centroid itself does).

Reads: RECEPTACLE_CLUSTER. Writes: OBJECT_CLUSTER, SEARCHED_RECEPTACLES.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import py_trees
from numpy.typing import NDArray
from py_trees.common import Status
from pydantic import Field

from drivers.transforms import yaw_of
from perception.types import Cluster
from skills import keys
from skills.actions import ArmTo, DriveTo, Look, LookAt, Perceive, Stand, TurnTo, stance_for, would_move
from skills.actions.flow import Again, Choose, OnFailure, only_if
from skills.base import Do, SkillFailure, SkillTree
from skills.context import RobotContext, planners_for
from skills.registry import register
from skills.spec import SkillSpec, StepParams, Text, TextList

#: Head frames integrated at each viewpoint before the object is located.
LOOK_FRAMES = 3
#: A map point answering the object's text at least this much near the receptacle is a hint
#: worth a closer look (the locate threshold is 0.6; a sub-patch object scores 0.4-0.85 on a
#: handful of points, a counter top under a "mug" query stays below 0.3).
HINT_SCORE = 0.4
#: Hint points within this of the best hint point make up the hint, m.
HINT_RADIUS = 0.15
#: A hint needs this many points (one stray voxel is noise).
HINT_MIN_POINTS = 2
#: Closer looks at hints per search.
MAX_HINTS = 2
#: A hint this close to one already looked at is the same spot, m.
HINT_SEPARATION = 0.3
#: Hints this close to a cluster already located are its bleed, m: teacher features of an
#: object's edge land on the depth of the surface behind it, decimetres away along the view.
KNOWN_CLEARANCE = 0.45
#: Steps towards a found object that is out of reach, per search: a standoff, then short
#: straight creeps while nothing is in front of the body.
MAX_APPROACHES = 3
#: Candidate clusters (best first) considered for reach and approach.
MAX_CANDIDATES = 3
#: A further candidate must be at least this tall to count as another instance of the object, m.
INSTANCE_MIN_HEIGHT = 0.015
#: An object counts as in reach when the arm reaches this far past its centroid, m: slack for
#: the grasp's orientation and push.
REACH_MARGIN = 0.08
#: The step straight towards an object still out of reach after its standoff, m, its speed
#: (m/s), and the clearance (m) the map must leave in front of the body (B1: 1.0 x 0.5 m,
#: `base_link` at its centre) for it to go on.
NUDGE = 0.15
NUDGE_SPEED = 0.1
NUDGE_CLEARANCE = 0.08
BODY_FRONT = 0.5
BODY_HALF_WIDTH = 0.25
BODY_TOP = 0.3
#: Receptacle fragments whose boxes are within this of each other are one receptacle, m.
RECEPTACLE_GAP = 0.3
#: The turn to face the receptacle is skipped when it is within this of straight ahead, rad.
FACING_TOLERANCE = 0.3
#: The wrist camera's look down at the receptacle: (distance m, elevation rad) tried in order.
RAISED_VIEWS = ((0.45, 0.9), (0.40, 0.7), (0.50, 0.5), (0.35, 0.5), (0.45, 0.3), (0.35, 0.2))
#: The raised camera's sweep: the width of a cell of the receptacle's top it looks at (m; its
#: view at 0.45 m spans about 0.6 m), and how far from the base a cell may be for the arm to
#: try the look from there (m, horizontal, from `base_link`).
SWEEP_SPACING = 0.4
SWEEP_RANGE = 1.3
#: Walks along the receptacle to look at cells out of the arm's range, per search.
MAX_SWEEP_WALKS = 2
#: A receptacle point within this of its top counts as the top (m).
TOP_LAYER = 0.08
#: Receptacles answering `within` searched per search (the first one, then others located).
MAX_RECEPTACLES = 3
#: A receptacle farther than this from the base (its box, in xy) is walked to before looking, m.
FAR = 1.5
#: The AnotherReceptacle recovery's exploration budget, s (simulated).
ANOTHER_EXPLORE_S = 45.0
#: What a cluster needs to be another receptacle worth walking to rather than the bleed of a
#: label onto the floor or a wall: a top this high (m), this wide both ways (m), this many points.
OTHER_MIN_TOP = 0.15
OTHER_MIN_WIDTH = 0.15
OTHER_MIN_POINTS = 20


def near_receptacle(cluster: Cluster, receptacle: Cluster | None, radius: float) -> bool:
    """True if `cluster`'s centroid is over `receptacle`'s xy footprint grown by `radius` m."""
    if receptacle is None:
        return True
    c = cluster.centroid
    lo, hi = receptacle.lower, receptacle.upper
    inside_xy = lo[0] - radius <= c[0] <= hi[0] + radius and lo[1] - radius <= c[1] <= hi[1] + radius
    return bool(inside_xy and c[2] >= lo[2] - 0.05)


def _box_gap(a_lo: NDArray, a_hi: NDArray, b_lo: NDArray, b_hi: NDArray) -> float:
    """Euclidean gap (m) between two axis-aligned boxes in xy (0 where they overlap)."""
    d = np.maximum(
        0.0, np.maximum(np.asarray(a_lo)[:2] - np.asarray(b_hi)[:2], np.asarray(b_lo)[:2] - np.asarray(a_hi)[:2])
    )
    return float(np.hypot(d[0], d[1]))


def receptacle_footprint(
    seed: Cluster | None, candidates: Sequence[Cluster], gap: float = RECEPTACLE_GAP
) -> Cluster | None:
    """The receptacle as one cluster: the candidate nearest `seed` (the cluster navigation went
    to; the best candidate if None) merged with every candidate whose box comes within `gap` m
    of those two, e.g. the fragments DBSCAN makes of a table top seen obliquely from
    afar. Returns `seed` unchanged when no candidate lies within `gap` of it."""
    pool = list(candidates)
    if not pool:
        return seed
    if seed is None:
        start = pool[0]
    else:
        gaps = [_box_gap(seed.lower, seed.upper, c.lower, c.upper) for c in pool]
        k = int(np.argmin(gaps))
        if gaps[k] > gap:
            return seed
        start = pool[k]
    members = [start] if seed is None else [seed, start]
    # Only clusters near the seed and its best match, not chains of them: a chain of stray
    # far-away fragments could otherwise stretch the footprint across the room.
    lo, hi = np.min([m.lower for m in members], axis=0), np.max([m.upper for m in members], axis=0)
    core_lo, core_hi = lo.copy(), hi.copy()
    for c in pool:
        if c is not start and _box_gap(core_lo, core_hi, c.lower, c.upper) <= gap:
            members.append(c)
            lo, hi = np.minimum(lo, c.lower), np.maximum(hi, c.upper)
    if len(members) == 1:
        return members[0]
    points = np.concatenate([np.asarray(m.points, dtype=np.float64).reshape(-1, 3) for m in members])
    n = int(sum(m.n_points for m in members))
    score = float(sum(m.score * m.n_points for m in members) / max(n, 1))
    return Cluster(points.mean(axis=0), hi - lo, lo, hi, n, score, start.label, points)


def hint_points(
    points: NDArray,
    scores: NDArray,
    receptacle: Cluster | None,
    radius: float,
    min_score: float = HINT_SCORE,
    spread: float = HINT_RADIUS,
    min_points: int = HINT_MIN_POINTS,
) -> NDArray | None:
    """(N, 3) map points forming the strongest weak hint of the object near the receptacle: the
    best-scoring point at `min_score` or more over the receptacle's grown footprint, with the
    qualifying points within `spread` m of it. None if there is no such point or fewer than
    `min_points` make the hint (one stray point is noise)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(scores, dtype=np.float64)
    keep = s >= min_score
    if receptacle is not None and keep.any():
        lo, hi = np.asarray(receptacle.lower), np.asarray(receptacle.upper)
        keep &= np.all((pts[:, :2] >= lo[:2] - radius) & (pts[:, :2] <= hi[:2] + radius), axis=1)
        keep &= pts[:, 2] >= lo[2] - 0.05
    if not keep.any():
        return None
    idx = np.nonzero(keep)[0]
    best = pts[idx[np.argmax(s[idx])]]
    near = idx[np.linalg.norm(pts[idx] - best, axis=1) <= spread]
    return pts[near] if len(near) >= min_points else None


def instances(
    candidates: Sequence[Cluster], separation: float, min_height: float = INSTANCE_MIN_HEIGHT
) -> list[Cluster]:
    """The best candidate that stands at least `min_height` m tall (else the best of all), and
    the others that look like further instances of the object, not its bleed onto the surface
    around it: at least `separation` m from every instance kept and
    at least `min_height` m tall (points of a table top answering "mug" beside a mug all lie
    at the table's height; an object stands up from it). Point counts are no guide: a mug
    seen by the wrist camera has ten times the points of one seen only by the head camera."""
    if not candidates:
        return []
    # The best standing candidate leads: a flat patch of the top that out-scores a real mug
    # would send the grasp into the table. Only when nothing stands up is a flat one taken.
    tall = [c for c in candidates if float(c.extent[2]) >= min_height]
    kept = [tall[0] if tall else candidates[0]]
    for c in tall:
        if c is kept[0]:
            continue
        if all(np.linalg.norm(np.asarray(c.centroid) - np.asarray(k.centroid)) >= separation for k in kept):
            kept.append(c)
    return kept


def other_receptacles(clusters: Sequence[Cluster], searched: Sequence[Cluster], min_score: float) -> list[Cluster]:
    """The `clusters` that are another receptacle worth walking to: scoring `min_score`, with a
    top, a width and points enough (`OTHER_MIN_*`; not a label's bleed onto the floor or a
    wall), and more than `RECEPTACLE_GAP` m from every one `searched`."""
    return [
        c
        for c in clusters
        if c.score >= min_score
        and float(c.upper[2]) >= OTHER_MIN_TOP
        and float(min(c.extent[0], c.extent[1])) >= OTHER_MIN_WIDTH
        and c.n_points >= OTHER_MIN_POINTS
        and all(_box_gap(c.lower, c.upper, s.lower, s.upper) > RECEPTACLE_GAP for s in searched)
    ]


def _cluster_of(points: NDArray, label: str, score: float) -> Cluster:
    lo, hi = points.min(axis=0), points.max(axis=0)
    return Cluster(points.mean(axis=0), hi - lo, lo, hi, len(points), score, label, points)


@dataclass
class _Search:
    """What SearchObject knows in this run, and what it does next (`mode`)."""

    receptacle: Cluster | None = None
    receptacle_seed: Cluster | None = None  # merged from afresh at every look, never grown
    viewpoints: list[tuple[str, float]] = field(default_factory=list)
    start_yaw: float = 0.0
    object: Cluster | None = None
    looked_from: list[str] = field(default_factory=list)
    hints_visited: list[NDArray] = field(default_factory=list)
    approaches: int = 0
    nudge_blocked: bool = False
    nudge_from: NDArray | None = None
    last_clusters: list[Cluster] = field(default_factory=list)
    unreachable: Cluster | None = None
    #: the next thing to do: "look", "turn", "hint", "raise", "walk", "approach", "nudge", "judge"
    mode: str = "look"
    turn_yaw: float = 0.0
    move_goal: tuple[float, float, float] | None = None
    move_tolerance: float = 0.12
    raise_views: list[LookAt] = field(default_factory=list)
    raised: bool = False
    restand: bool = False  # the raise failed where the body stands: again from the stance
    sweep: list[NDArray] | None = None  # the top's cells not yet looked at (None: not started)
    sweep_walks: int = 0
    searched: list[Cluster] = field(default_factory=list)  # receptacles searched before this one
    done: bool = False


class SearchObject(SkillTree):
    """Locate `object_text` on or near the receptacle, looking closer and around before giving up.

    Perceive (re-locate the receptacle; face it?) -> again until found: one of
    look: Look (head, `LOOK_FRAMES`) -> Perceive (decide) | turn: TurnTo |
    hint: DriveTo (the hint's standoff) | raise: ArmTo (wrist camera over the receptacle) ->
    Look (wrist) -> Perceive (decide) | approach: DriveTo (the object's standoff) -> Look ->
    Perceive (judge the reach) | nudge: creep towards the object | judge: Look -> Perceive.
    Every decision (locate, query, grid, IK, standoff search) runs as a job; the decision says
    what comes next, fails with the reason, or has found the object.
    """

    def __init__(
        self,
        ctx: RobotContext,
        object_text: str,
        within: str | None = None,
        negatives: Sequence[str] = (),
        name: str = "SearchObject",
        raise_camera: bool = True,
        approach: bool = True,
    ) -> None:
        if not object_text:
            raise ValueError(f"{name}: object text is required")
        self.object_text = object_text
        self.within = within
        self.negatives = list(negatives) or None
        self.raise_camera = raise_camera
        self.approach = approach
        self.search = _Search()

        def head_look(n: str) -> Look:
            return Look(ctx, frames=LOOK_FRAMES, name=n)

        def decide(n: str, fn) -> Perceive:
            return Perceive(ctx, lambda: self._job(fn), on_result=self._decided, name=n)

        def drive(n: str, why: str) -> OnFailure:
            goal = DriveTo(
                ctx, lambda: self.search.move_goal, None, tolerance=lambda: self.search.move_tolerance, name=n
            )
            return OnFailure(goal, lambda reason: self._move_stopped(why, reason), name=f"{n}OrStop")

        def back_to_look(n: str) -> Do:
            return Do(n, ctx, self._back_to_look)

        raise_camera_views = OnFailure(
            py_trees.composites.Sequence(
                "Raise",
                memory=True,
                children=[
                    OnFailure(
                        ArmTo(ctx, lambda: self.search.raise_views, what="raise_camera", name="RaiseCamera"),
                        self._raise_again,
                        name="RaiseCameraOrStand",
                    ),
                    only_if(
                        lambda: self.search.restand,
                        py_trees.composites.Sequence(
                            "RaiseFromTheStance",
                            memory=True,
                            children=[
                                Stand(ctx, lambda: stance_for(self.search.raise_views[0].point), name="StandToRaise"),
                                ArmTo(ctx, lambda: self.search.raise_views, what="raise_camera", name="RaiseAgain"),
                            ],
                        ),
                        name="IfRaiseFailed",
                    ),
                    Do("Raised", ctx, self._raised),
                ],
            ),
            self._raise_skipped,
            name="RaiseCameraOrSkip",
        )
        branches = {
            "look": py_trees.composites.Sequence(
                "LookHere", memory=True, children=[head_look("LookHead"), decide("DecideAfterLook", self._after_look)]
            ),
            "turn": py_trees.composites.Sequence(
                "Turn",
                memory=True,
                children=[
                    OnFailure(
                        TurnTo(ctx, yaw=lambda: self.search.turn_yaw, name="TurnToViewpoint"),
                        self._turn_skipped,
                        name="TurnOrSkip",
                    ),
                    back_to_look("ThenLook"),
                ],
            ),
            "hint": py_trees.composites.Sequence(
                "CloserLook", memory=True, children=[drive("DriveToHint", "hint"), back_to_look("ThenLookAtHint")]
            ),
            "walk": py_trees.composites.Sequence(
                "AlongReceptacle",
                memory=True,
                children=[drive("DriveAlong", "walk"), back_to_look("ThenLookThere")],
            ),
            "raise": py_trees.composites.Sequence(
                "RaisedCamera",
                memory=True,
                children=[
                    raise_camera_views,
                    only_if(lambda: self.search.raised, Look(ctx, camera="wrist", name="LookWrist"), name="IfRaised"),
                    decide("DecideAfterRaise", self._after_raise),
                ],
            ),
            "approach": py_trees.composites.Sequence(
                "Approach",
                memory=True,
                children=[
                    drive("DriveToObject", "approach"),
                    head_look("LookNearer"),
                    decide("JudgeReach", self._after_approach),
                ],
            ),
            "nudge": Do("Creep", ctx, self._creep, uses_base=True),
            "judge": py_trees.composites.Sequence(
                "LookAgain",
                memory=True,
                children=[head_look("LookAfterCreep"), decide("JudgeReachAgain", self._after_approach)],
            ),
        }
        loop = Again(
            Choose("Next", lambda: self.search.mode, branches),
            when=lambda status: status == Status.SUCCESS and not self.search.done,
            name="UntilFound",
        )
        sequence = py_trees.composites.Sequence(
            "Search", memory=True, children=[decide("FaceReceptacle?", self._face_check), loop]
        )
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.RECEPTACLE_CLUSTER,),
            writes=(keys.OBJECT_CLUSTER, keys.SEARCHED_RECEPTACLES),
            uses_base=True,
            uses_arm=True,
            on_start=self._reset,
        )

    def _reset(self) -> None:
        receptacle = self.read(keys.RECEPTACLE_CLUSTER)
        self.write(keys.SEARCHED_RECEPTACLES, [])
        self.search = _Search(
            receptacle=receptacle,
            receptacle_seed=receptacle,
            viewpoints=self._fresh_viewpoints(),
            start_yaw=yaw_of(self.ctx.T_map_base()),
        )

    # -- read-only views for reports and tests --------------------------------------------------
    @property
    def looked_from(self) -> list[str]:
        """The viewpoints looked from after the first, in order ("turn +0.60", "raise", ...)."""
        return self.search.looked_from

    @property
    def receptacle(self) -> Cluster | None:
        """The receptacle's merged footprint as last re-located."""
        return self.search.receptacle

    @property
    def object(self) -> Cluster | None:
        return self.search.object

    # -- the decisions: each runs as a job on the base pose when it started --------------------
    def _job(self, decide) -> Any:
        T_map_base = self.ctx.T_map_base()

        def work(cancel: threading.Event) -> None:
            decide(T_map_base)

        return work

    def _decided(self, _: Any) -> Status:
        if self.search.done or self.search.mode in ("approach", "hint", "walk"):
            self.ctx.base.stop()  # looked and chose: stand still while deciding where to go
        return Status.SUCCESS

    def _face_check(self, T: NDArray[np.float64]) -> None:
        """A retried search may start turned away (a recovery looked elsewhere): face first; or
        far from the receptacle (a recovery explored until it saw another one): walk there."""
        self._refresh_receptacle()
        if self._walk_if_far(T):
            return
        offset = self._facing_offset(T)
        if offset is not None and abs(offset) > FACING_TOLERANCE:
            self.search.looked_from.append("face receptacle")
            self._turn_to(self._receptacle_bearing(T))
        else:
            self.search.mode = "look"

    def _walk_if_far(self, T_map_base: NDArray[np.float64]) -> bool:
        """Walk to a standoff for the receptacle when it is more than `FAR` m away (its box, in
        xy): looks from there would not resolve what lies on it. False when near or no
        standoff is free (the viewpoints then start from here)."""
        receptacle, xy = self.search.receptacle, T_map_base[:2, 3]
        if receptacle is None:
            return False
        if _box_gap(receptacle.lower, receptacle.upper, xy, xy) <= FAR:
            return False
        grid = self.ctx.perception.grid(None)
        goal = planners_for(self.ctx).standoff_pose(
            grid, receptacle, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None
        )
        if goal is None:
            return False
        c = receptacle.centroid
        self.search.looked_from.append(f"walk to {self.within or 'the receptacle'} ({c[0]:.2f}, {c[1]:.2f})")
        self._move_to((goal.x, goal.y, goal.yaw), 0.12, "walk")
        return True

    def _after_look(self, T: NDArray[np.float64]) -> None:
        found = self._look_objects()
        if found and self._found(found, T):
            return
        if self._hint(T):
            return
        self._next_viewpoint(T)

    def _after_raise(self, T: NDArray[np.float64]) -> None:
        if self.search.raised:
            found = self._look_objects()
            if found and self._found(found, T):
                return
        self._next_viewpoint(T)

    # -- perception ----------------------------------------------------------------------------
    def _refresh_receptacle(self) -> None:
        """Re-locate the receptacle on the current map and merge its fragments (see module doc)."""
        if not self.within:
            return
        state = self.search
        clusters = self.ctx.perception.locate(self.within, None)  # type: ignore[arg-type]
        good = [c for c in clusters if c.score >= self.ctx.config.min_cluster_score]
        merged = receptacle_footprint(state.receptacle_seed, good)
        if merged is None:
            return
        before = state.receptacle
        state.receptacle = merged
        if before is None or not (
            np.allclose(before.lower, merged.lower, atol=0.05) and np.allclose(before.upper, merged.upper, atol=0.05)
        ):
            self.log(
                "receptacle_refreshed",
                text=self.within,
                lower=[float(v) for v in merged.lower],
                upper=[float(v) for v in merged.upper],
            )

    def _look_objects(self) -> list[Cluster]:
        """Locate the object on the map as it is (the Look before integrated the frames): its
        passing clusters over the receptacle, best first."""
        self._refresh_receptacle()
        clusters = self.ctx.perception.locate(self.object_text, self.negatives)
        self.search.last_clusters = list(clusters)
        radius = self.ctx.config.search_radius
        return [
            c
            for c in clusters
            if c.score >= self.ctx.config.min_cluster_score and near_receptacle(c, self.search.receptacle, radius)
        ]

    # -- a closer look at a weak hint ----------------------------------------------------------
    def _hint(self, T_map_base: NDArray[np.float64]) -> bool:
        """Step to a standoff for the strongest weak hint not yet visited (False if there is
        none, no hint looks are left, or no standoff can be found)."""
        state = self.search
        if len(state.hints_visited) >= MAX_HINTS or state.receptacle is None:
            return False
        if any(kind == "turn" for kind, _ in state.viewpoints):
            return False  # turning costs less than a walk: the hint waits for the turns
        result = self.ctx.perception.query([self.object_text], self.negatives)
        points, scores = np.asarray(result.points), np.asarray(result.scores)
        known = [np.asarray(c.centroid) for c in state.last_clusters if c.score >= self.ctx.config.min_cluster_score]
        for spot, clear in [
            *((h, HINT_SEPARATION) for h in state.hints_visited),
            *((k, KNOWN_CLEARANCE) for k in known),
        ]:
            far = np.linalg.norm(points - spot, axis=1) > clear
            points, scores = points[far], scores[far]
        hint = hint_points(points, scores, state.receptacle, self.ctx.config.search_radius)
        if hint is None:
            return False
        centre = hint.mean(axis=0)
        state.hints_visited.append(centre)
        planners = planners_for(self.ctx)
        if planners.reachable(T_map_base, centre):
            return False  # as close as the base gets: the other viewpoints look from here
        xy = T_map_base[:2, 3]
        grid = self.ctx.perception.grid(None)
        spot = _cluster_of(hint, self.object_text, HINT_SCORE)
        goal = planners.standoff_pose(grid, spot, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None)
        if goal is None:
            return False
        state.looked_from.append(f"hint ({centre[0]:.2f}, {centre[1]:.2f})")
        self.log(
            "search_hint",
            text=self.object_text,
            centroid=[float(v) for v in centre],
            n_points=int(len(hint)),
            goal=[float(goal.x), float(goal.y), float(goal.yaw)],
        )
        self._move_to((goal.x, goal.y, goal.yaw), 0.12, "hint")
        return True

    def _move_to(self, goal: tuple[float, float, float], tolerance: float, mode: str) -> None:
        self.search.move_goal = (float(goal[0]), float(goal[1]), float(goal[2]))
        self.search.move_tolerance = tolerance
        self.search.mode = mode

    def _move_stopped(self, why: str, reason: str) -> None:
        """A move that cannot be finished: look (hint) or judge the reach (approach) from here."""
        if why in ("hint", "walk"):
            self.log("viewpoint_skipped", reason=f"{why}: {reason}")
        else:
            self.log("approach_stopped", reason=reason)

    def _back_to_look(self) -> Status:
        self.search.mode = "look"
        return Status.SUCCESS

    # -- found: step closer if out of reach ----------------------------------------------------
    def _found(self, candidates: list[Cluster], T_map_base: NDArray[np.float64]) -> bool:
        """Take the best candidate the arm reaches from here; else step to a standoff from which
        one of them is within reach (best first, `MAX_CANDIDATES` tried). False when none is
        reachable from anywhere free: the search goes on (another instance may turn up) and
        fails at the end with the reason."""
        if not self.approach:
            return self._success(candidates[0])
        candidates = instances(candidates, self.ctx.config.same_object_radius)
        for cluster in candidates[:MAX_CANDIDATES]:
            if self._in_reach(T_map_base, cluster):
                return self._success(cluster)
        for cluster in candidates[:MAX_CANDIDATES]:
            goal = self._standoff_for(cluster, T_map_base)
            if goal is not None:
                self.write(keys.OBJECT_CLUSTER, cluster)
                self.log(
                    "object_found",
                    text=self.object_text,
                    centroid=[float(v) for v in cluster.centroid],
                    views=self.search.looked_from,
                )
                self._start_approach(cluster, goal)
                return True
        self.search.unreachable = candidates[0]
        self.log(
            "object_unreachable",
            text=self.object_text,
            centroid=[float(v) for v in candidates[0].centroid],
            candidates=len(candidates),
        )
        return False

    def _in_reach(self, T_map_base: NDArray[np.float64], cluster: Cluster) -> bool:
        """Does the arm reach past `cluster`'s centroid by `REACH_MARGIN` (horizontally, away
        from the base)? Position-only reach at the centroid itself holds with the arm stretched
        out, where no grasp orientation fits."""
        c = np.asarray(cluster.centroid, dtype=np.float64)
        away = c[:2] - T_map_base[:2, 3]
        n = float(np.linalg.norm(away))
        beyond = c.copy()
        if n > 1e-6:
            beyond[:2] += away / n * REACH_MARGIN
        return bool(planners_for(self.ctx).reachable(T_map_base, beyond))

    def _success(self, cluster: Cluster) -> bool:
        self.write(keys.OBJECT_CLUSTER, cluster)
        self.log(
            "object_found",
            text=self.object_text,
            centroid=[float(v) for v in cluster.centroid],
            views=self.search.looked_from,
        )
        self.search.done = True
        return True

    def _standoff_for(self, cluster: Cluster, T_map_base: NDArray[np.float64]) -> Any:
        """A base goal from which the arm reaches `cluster`'s centroid, directly or after the
        creeps (None if motion finds no such pose: its fallback, a pose merely facing the
        object from wherever is free, is not taken)."""
        planners = planners_for(self.ctx)
        xy = T_map_base[:2, 3]
        grid = self.ctx.perception.grid(None)
        goal = planners.standoff_pose(
            grid, cluster, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None
        )
        if goal is None:
            return None
        # reached from the goal, or from where the creeps (MAX_APPROACHES - 1 of NUDGE) could
        # take the base from it if the body finds room in front of it
        target = np.asarray(cluster.centroid, dtype=np.float64)
        toward = target[:2] - np.array([goal.x, goal.y])
        toward /= float(np.linalg.norm(toward)) or 1.0
        for step in range(MAX_APPROACHES):
            T_goal = T_map_base.copy()
            c, s = math.cos(goal.yaw), math.sin(goal.yaw)
            T_goal[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            T_goal[:2, 3] = np.array([goal.x, goal.y]) + toward * NUDGE * step
            if planners.reachable(T_goal, target):
                return goal
        self.log(
            "standoff_refused",
            text=self.object_text,
            goal=[float(goal.x), float(goal.y), float(goal.yaw)],
            reason="the arm does not reach the object from it",
        )
        return None

    def _start_approach(self, cluster: Cluster, goal: Any, kind: str = "standoff") -> None:
        """Step to `goal`, a standoff for `cluster` (out of the arm's reach from here)."""
        state = self.search
        state.object = cluster
        state.approaches += 1
        self.log(
            "object_approach", goal=[float(goal.x), float(goal.y), float(goal.yaw)], attempt=state.approaches, kind=kind
        )
        self._move_to((goal.x, goal.y, goal.yaw), 0.12 if kind == "standoff" else 0.05, "approach")

    def _after_approach(self, T_map_base: NDArray[np.float64]) -> None:
        """Judge the reach from where the approach (or a creep) left the base."""
        state = self.search
        assert state.object is not None
        # The frames were integrated from here: the object's cluster gains the nearer, denser
        # view (a few far points can put its centroid decimetres off). Keep the cluster of the
        # object approached (nearest its centroid), not whatever now ranks first: a new false
        # positive must not redirect the arm skills to a spot the base did not approach.
        found = self._look_objects()
        same = self._same_object(state.object)
        if same is not None:
            state.object = same
            self.write(keys.OBJECT_CLUSTER, same)
        if float(state.object.extent[2]) < INSTANCE_MIN_HEIGHT:
            # What was approached lies flat on the top (a patch answering the query from afar);
            # from nearer, an instance that stands up is the object.
            standing = [
                c
                for c in instances(found, self.ctx.config.same_object_radius)
                if float(c.extent[2]) >= INSTANCE_MIN_HEIGHT
            ]
            if standing:
                self.log(
                    "object_switched",
                    text=self.object_text,
                    reason="the approached cluster is flat",
                    centroid=[float(v) for v in standing[0].centroid],
                )
                state.object = standing[0]
                self.write(keys.OBJECT_CLUSTER, state.object)
        planners = planners_for(self.ctx)
        if self._in_reach(T_map_base, state.object):
            state.done = True
            return
        for cluster in found[:MAX_CANDIDATES]:  # another instance in reach from here will do
            if self._in_reach(T_map_base, cluster):
                self._success(cluster)
                return
        if state.approaches < MAX_APPROACHES and not state.nudge_blocked:
            # the standoff was chosen at the edge of the arm's reach and the base stopped within
            # its tolerance of it: step the shortfall straight towards the object
            state.approaches += 1
            state.nudge_from = T_map_base[:2, 3].copy()
            self.log("object_approach", attempt=state.approaches, kind="nudge", distance=NUDGE)
            state.mode = "nudge"
            return
        if planners.reachable(T_map_base, state.object.centroid):
            state.done = True  # without the margin, as close as the base gets: the grasp decides
            return
        raise SkillFailure(
            f"{self.object_text!r} still out of the arm's reach after approaching it {state.approaches} times"
        )

    def _creep(self) -> Status:
        """Creep `NUDGE` m towards the object (turning to face it), stopping early where the map
        has anything within `NUDGE_CLEARANCE` of the body's front; then look and judge again."""
        state = self.search
        assert state.object is not None and state.nudge_from is not None
        T = self.ctx.T_map_base()
        xy = T[:2, 3]
        toward = np.asarray(state.object.centroid[:2], dtype=np.float64) - xy
        heading = math.remainder(math.atan2(toward[1], toward[0]) - yaw_of(T), math.tau)
        moved = float(np.linalg.norm(xy - state.nudge_from))
        blocked = self._front_blocked(T)
        if moved >= NUDGE or blocked:
            state.nudge_blocked = blocked
            self.ctx.base.stop()
            state.mode = "judge"
            return Status.SUCCESS
        wz = float(np.clip(1.5 * heading, -0.4, 0.4))
        self.ctx.base.set_velocity(NUDGE_SPEED if abs(heading) < 0.3 else 0.0, 0.0, wz)
        return Status.RUNNING

    def _front_blocked(self, T_map_base: NDArray[np.float64]) -> bool:
        """Anything in the map within `NUDGE_CLEARANCE` of the body's front face? Probed across
        it (`base_link` x = `BODY_FRONT`) from 0.15 m above the floor to `BODY_TOP` above
        `base_link` (which sits at the standing height), the folded arm included."""
        ys = np.linspace(-BODY_HALF_WIDTH, BODY_HALF_WIDTH, 5)
        zs = np.linspace(0.15, float(T_map_base[2, 3]) + BODY_TOP, 4)
        front = [(T_map_base @ np.array([BODY_FRONT, y, 0.0, 1.0]))[:2] for y in ys]
        points = np.array([[p[0], p[1], z] for p in front for z in zs])
        return bool(np.min(self.ctx.perception.distance(points)) < NUDGE_CLEARANCE)

    def _same_object(self, approached: Cluster) -> Cluster | None:
        """The current cluster of `approached`: the passing cluster nearest its centroid, within
        `same_object_radius` m (None if perception no longer has it there)."""
        cfg = self.ctx.config
        best, best_d = None, cfg.same_object_radius
        for cluster in self.search.last_clusters:
            if cluster.score < cfg.min_cluster_score:
                continue
            d = float(np.linalg.norm(np.asarray(cluster.centroid) - np.asarray(approached.centroid)))
            if d <= best_d:
                best, best_d = cluster, d
        return best

    # -- viewpoints ----------------------------------------------------------------------------
    def _receptacle_bearing(self, T_map_base: NDArray[np.float64]) -> float:
        """Yaw (rad, map) from the base to the receptacle footprint's centre; the search's
        starting yaw when there is no receptacle."""
        receptacle = self.search.receptacle
        if receptacle is None:
            return self.search.start_yaw
        xy = T_map_base[:2, 3]
        c = (np.asarray(receptacle.lower) + np.asarray(receptacle.upper)) / 2.0  # footprint centre
        return float(math.atan2(c[1] - xy[1], c[0] - xy[0]))

    def _facing_offset(self, T_map_base: NDArray[np.float64]) -> float | None:
        if self.search.receptacle is None:
            return None
        return math.remainder(self._receptacle_bearing(T_map_base) - yaw_of(T_map_base), math.tau)

    def _turn_to(self, yaw: float) -> None:
        self.search.turn_yaw = math.remainder(yaw, math.tau)
        self.search.mode = "turn"

    def _next_viewpoint(self, T_map_base: NDArray[np.float64]) -> None:
        state = self.search
        if state.sweep and self._next_sweep(T_map_base):
            return
        if not state.viewpoints and self._next_receptacle(T_map_base):
            return
        if not state.viewpoints:
            where = f" on/near {self.within!r}" if self.within else ""
            if state.unreachable is not None:
                c = state.unreachable.centroid
                raise SkillFailure(
                    f"{self.object_text!r} found at ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}){where} but no free "
                    f"base pose has it within the arm's reach"
                )
            if self.within and state.receptacle is not None:
                self.write(keys.SEARCHED_RECEPTACLES, [*state.searched, state.receptacle])
            raise SkillFailure(
                f"object not found: {self.object_text!r}{where} (looked from {len(state.looked_from) + 1} viewpoints)"
            )
        kind, offset = state.viewpoints.pop(0)
        if kind == "turn":
            state.looked_from.append(f"turn {offset:+.2f}")
            self._turn_to(self._receptacle_bearing(T_map_base) + offset)
            return
        state.sweep = self.sweep_targets(T_map_base)
        self._next_viewpoint(T_map_base)

    def _fresh_viewpoints(self) -> list[tuple[str, float]]:
        offsets = np.cumsum(self.ctx.config.look_around_yaws) if self.ctx.config.look_around_yaws else []
        viewpoints: list[tuple[str, float]] = [("turn", float(o)) for o in offsets]
        if self.raise_camera and self.ctx.wrist_camera is not None:
            viewpoints.append(("raise", 0.0))
        return viewpoints

    def _next_receptacle(self, T_map_base: NDArray[np.float64]) -> bool:
        """Walk to the nearest receptacle answering `within` that is not one searched already
        and search it from the first viewpoint (False when there is none, or `MAX_RECEPTACLES`
        have been searched)."""
        state = self.search
        if not self.within or state.receptacle is None or len(state.searched) + 1 >= MAX_RECEPTACLES:
            return False
        searched = [*state.searched, state.receptacle]
        clusters = self.ctx.perception.locate(self.within, None)  # type: ignore[arg-type]
        others = other_receptacles(clusters, searched, self.ctx.config.min_cluster_score)
        xy = T_map_base[:2, 3]
        others.sort(key=lambda c: float(np.linalg.norm(np.asarray(c.centroid)[:2] - xy)))
        planners = planners_for(self.ctx)
        grid = self.ctx.perception.grid(None)
        for other in others:
            goal = planners.standoff_pose(
                grid, other, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None
            )
            if goal is None:
                continue
            state.searched = searched
            state.receptacle = state.receptacle_seed = other
            state.viewpoints = self._fresh_viewpoints()
            state.sweep, state.sweep_walks, state.hints_visited = None, 0, []
            c = other.centroid
            state.looked_from.append(f"another {self.within} ({c[0]:.2f}, {c[1]:.2f})")
            self.log(
                "search_next_receptacle",
                text=self.within,
                centroid=[float(v) for v in c],
                goal=[goal.x, goal.y, goal.yaw],
            )
            self._move_to((goal.x, goal.y, goal.yaw), 0.12, "walk")
            return True
        return False

    # -- the raised wrist camera ---------------------------------------------------------------
    def sweep_targets(self, T_map_base: NDArray[np.float64] | None = None) -> list[NDArray[np.float64]]:
        """Where the raised wrist camera looks (map, m), nearest the base first: the centre of
        each `SWEEP_SPACING` cell of the receptacle's footprint that its top-layer points cover
        (every cell when none does: a footprint given without points), at the top's height;
        0.8 m ahead without a receptacle."""
        T_map_base = self.ctx.T_map_base() if T_map_base is None else T_map_base
        receptacle = self.search.receptacle
        if receptacle is None:
            return [T_map_base[:3, 3] + T_map_base[:3, 0] * 0.8]
        lo, hi = np.asarray(receptacle.lower, dtype=np.float64), np.asarray(receptacle.upper, dtype=np.float64)
        counts = np.maximum(1, np.ceil((hi[:2] - lo[:2]) / SWEEP_SPACING - 1e-9)).astype(int)
        pitch = (hi[:2] - lo[:2]) / counts
        cells = {(i, j) for i in range(counts[0]) for j in range(counts[1])}
        points = np.asarray(receptacle.points, dtype=np.float64).reshape(-1, 3)
        top = points[
            (points[:, 2] >= hi[2] - TOP_LAYER) & np.all((points[:, :2] >= lo[:2]) & (points[:, :2] <= hi[:2]), axis=1)
        ]
        if len(top):
            idx = np.minimum(((top[:, :2] - lo[:2]) / np.maximum(pitch, 1e-9)).astype(int), counts - 1)
            covered = {(int(i), int(j)) for i, j in idx} & cells
            cells = covered or cells
        xy = T_map_base[:2, 3]
        targets = [np.array([lo[0] + (i + 0.5) * pitch[0], lo[1] + (j + 0.5) * pitch[1], hi[2]]) for i, j in cells]
        return sorted(targets, key=lambda t: (float(np.linalg.norm(t[:2] - xy)), tuple(t)))

    def _next_sweep(self, T_map_base: NDArray[np.float64]) -> bool:
        """Look at the nearest cell left within the arm's range, else walk towards the nearest
        one left (False when the sweep is over)."""
        state = self.search
        assert state.sweep is not None
        xy = T_map_base[:2, 3]
        state.sweep.sort(key=lambda t: float(np.linalg.norm(t[:2] - xy)))
        if float(np.linalg.norm(state.sweep[0][:2] - xy)) <= SWEEP_RANGE:
            target = state.sweep.pop(0)
            state.looked_from.append(f"raise ({target[0]:.2f}, {target[1]:.2f})")
            # lower, farther views when the arm cannot reach the first (the Z1 cannot point
            # steeply down from high)
            state.raise_views = [LookAt(target, distance, elevation, 0.0) for distance, elevation in RAISED_VIEWS]
            state.raised = state.restand = False
            state.mode = "raise"
            return True
        planners = planners_for(self.ctx)
        grid = self.ctx.perception.grid(None) if state.sweep_walks < MAX_SWEEP_WALKS else None
        while state.sweep and state.sweep_walks < MAX_SWEEP_WALKS:
            target = state.sweep[0]
            state.sweep_walks += 1
            spot = _cluster_of(target[None, :], self.within or self.object_text, HINT_SCORE)
            goal = planners.standoff_pose(
                grid, spot, (float(xy[0]), float(xy[1])), self.ctx.config.object_standoff, None
            )
            if goal is None:
                state.sweep.pop(0)
                continue
            state.looked_from.append(f"walk ({target[0]:.2f}, {target[1]:.2f})")
            self.log(
                "search_walk", text=self.object_text, toward=[float(v) for v in target], goal=[goal.x, goal.y, goal.yaw]
            )
            self._move_to((goal.x, goal.y, goal.yaw), 0.12, "walk")
            return True
        state.sweep = []
        return False

    def _turn_skipped(self, reason: str) -> None:
        """The turn to this viewpoint is refused (a person beside the body): look from here."""
        self.log("viewpoint_skipped", reason=reason)

    def _raise_again(self, reason: str) -> Status:
        """The raise did not plan from the body's height: again from the look's stance, if
        that is another height; else this viewpoint fails."""
        if not would_move(self.ctx, stance_for(self.search.raise_views[0].point)):
            return Status.FAILURE
        self.search.restand = True
        return Status.SUCCESS

    def _raise_skipped(self, reason: str) -> None:
        """This viewpoint is out of reach: the next one."""
        self.log("viewpoint_skipped", reason=reason)
        self.search.raised = False

    def _raised(self) -> Status:
        self.search.raised = True
        return Status.SUCCESS


# -- the mission step ---------------------------------------------------------------------------


class SearchObjectParams(StepParams):
    """Locate `object` on or near the receptacle `within`."""

    object: Text
    within: Text | None = None
    negatives: TextList = Field(default_factory=list, max_length=16)


class AnotherReceptacle(SkillTree):
    """Recovery: explore until a receptacle answering `within` shows up away from every one the
    failed search looked at (`keys.SEARCHED_RECEPTACLES`, `other_receptacles`), and make it the
    one the retried search starts at (`keys.RECEPTACLE_CLUSTER`; the search walks there).

    "From the cart" in a room with three carts: exploration stopped at the first cart it saw,
    and the object is on one nobody has seen yet. Fails at once when the search found nothing
    to look past (it failed for another reason), and with "explored everything reachable"
    when no frontier is left."""

    def __init__(self, ctx: RobotContext, within: str, timeout: float = ANOTHER_EXPLORE_S, name: str = "") -> None:
        from skills.explore import Explore

        name = name or f"Another{within.title().replace(' ', '')}"
        self.within = within
        self.explore = Explore(ctx, until=[within], timeout=timeout, pick=self._pick, name=f"{name}:Explore")
        sequence = py_trees.composites.Sequence(
            name,
            memory=True,
            children=[Do("Searched?", ctx, self._check), self.explore, Do("SearchThere", ctx, self._hand_over)],
        )
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.SEARCHED_RECEPTACLES,),
            writes=(keys.RECEPTACLE_CLUSTER,),
            uses_base=True,
        )

    def _searched(self) -> list[Cluster]:
        return list(self.read(keys.SEARCHED_RECEPTACLES) or [])

    def _check(self) -> Status:
        if not self._searched():
            raise SkillFailure(f"no {self.within!r} searched in full: nothing to look past")
        return Status.SUCCESS

    def _pick(self, text: str, clusters: list[Cluster]) -> Cluster | None:
        others = other_receptacles(clusters, self._searched(), self.ctx.config.min_cluster_score)
        return others[0] if others else None

    def _hand_over(self) -> Status:
        found = self.explore.seen[self.within]
        self.write(keys.RECEPTACLE_CLUSTER, found)
        self.log("another_receptacle", text=self.within, centroid=[float(v) for v in found.centroid])
        return Status.SUCCESS


def _recoveries(p: SearchObjectParams, ctx: RobotContext) -> list:
    from skills.recoveries import BackUp, LookAround

    other_viewpoint = py_trees.composites.Sequence(
        "search_object:OtherViewpoint",
        memory=True,
        children=[
            BackUp(ctx, distance=0.3, name="search_object:BackUp"),
            LookAround(ctx, angle=1.2, name="search_object:LookLeft"),
        ],
    )
    if not p.within:
        return [other_viewpoint]
    return [other_viewpoint, AnotherReceptacle(ctx, p.within, name="search_object:AnotherReceptacle")]


SEARCH_OBJECT = register(
    SkillSpec(
        name="search_object",
        params=SearchObjectParams,
        build=lambda p, ctx: SearchObject(ctx, object_text=p.object, within=p.within, negatives=p.negatives),
        timeout=120.0,
        recoveries=_recoveries,
        writes=(keys.OBJECT_CLUSTER,),
        clears=(keys.PART_CLUSTER, keys.GRASP_PLAN, keys.VIEWS_DONE),
        goal=lambda p: {"object": p.object, "within": p.within},
        from_task=lambda task: {"object": task.object, "within": task.within} if task.object else None,
        summary="locate `object` on or near the receptacle `within`",
    )
)
