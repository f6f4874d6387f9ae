"""Where to stand to work at a receptacle: a standoff base pose facing it, on free cells,
reachable by base path, from which the arm reaches the target.

Candidates lie on rings around the target, or around each of several candidate target points
(a receptacle's top surface: the arm must reach one of them), radii `standoffs`, `n_headings`
directions; each faces its target (base x axis towards it, so the forward-mounted arm points at it). A candidate
is kept if the B1's rectangular footprint there is clear (`footprint_free`), its cell is
not lethal in the traversal cost map, its way to the target is seen ground (`sees_target`), the base can drive there from the
robot (one Dijkstra search from the robot serves all candidates), and IK reaches the target
from it (`motion.ik.reach`, the body in the target's stance: `motion.stance`) free of
self-collision and of the robot's body. Candidates on
observed ground come first; among them the cheapest by path cost + `standoff_weight` x
|radius - preferred| wins.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from drivers import b1_model
from drivers.transforms import Matrix4, se2
from motion.collision import ArmCollision
from motion.grid_planner import GridPath, GridPlanner, GridSearch
from motion.ik import IKOptions, IKResult, reach
from motion.stance import base_height_for
from motion.z1_kinematics import Z1Kinematics
from perception.types import SemanticGrid

B1_STAND_HEIGHT = b1_model.STAND_HEIGHT
"""Height (m) of `base_link` above the floor when the B1 stands (HighCmd bodyHeight 0)."""
B1_FOOTPRINT_HALF = b1_model.FOOTPRINT_HALF
"""Half length and half width (m) of the B1 body's footprint about `base_link`."""


def footprint_free(
    grid: SemanticGrid,
    x: float,
    y: float,
    yaw: float,
    half_extents: tuple[float, float] = B1_FOOTPRINT_HALF,
    margin: float = 0.05,
) -> bool:
    """True if the B1's oriented rectangle (plus `margin` m) at (x, y, yaw) covers no occupied
    cell and stays on the grid. The circular inflation of the path search cannot tell whether a
    1 m long body fits beside a table; a goal pose must. Occupancy, not `cost`: the grid's cost is
    already inflated (lethal well outside the obstacle), which would push every pose too far."""
    hx, hy = half_extents[0] + margin, half_extents[1] + margin
    step = grid.resolution / 2
    u, v = np.meshgrid(np.arange(-hx, hx + 1e-9, step), np.arange(-hy, hy + 1e-9, step))
    c, s = np.cos(yaw), np.sin(yaw)
    px = x + c * u.ravel() - s * v.ravel()
    py = y + s * u.ravel() + c * v.ravel()
    i = np.floor((py - grid.origin_y) / grid.resolution).astype(np.int64)
    j = np.floor((px - grid.origin_x) / grid.resolution).astype(np.int64)
    H, W = grid.shape
    if np.any((i < 0) | (i >= H) | (j < 0) | (j >= W)):
        return False
    return not bool(np.any(np.asarray(grid.occupancy)[i, j]))


def sees_target(grid: SemanticGrid, x: float, y: float, target: NDArray[np.floating], near: float = 0.5) -> bool:
    """True if the way from a base at (x, y) to `target` (map, m) is seen ground up to the target.

    Walking the segment from the base to the target, every cell farther than `near` m from the
    base (the floor under and just in front of the robot is often out of view) must be observed
    until the first occupied cell (the receptacle's edge) or the target itself. A pose on the far
    side of a wall nobody has seen, which the arm's IK alone would accept, fails: its way to the
    target runs through unobserved cells.
    """
    start, end = np.array([x, y], dtype=np.float64), np.asarray(target[:2], dtype=np.float64)
    length = float(np.linalg.norm(end - start))
    if length <= near:
        return True
    occupancy, known = np.asarray(grid.occupancy), np.asarray(grid.known)
    H, W = grid.shape
    for s in np.arange(near, length, grid.resolution / 2):
        i, j = grid.cell_of(*(start + (end - start) * (s / length)))
        if not (0 <= i < H and 0 <= j < W):
            return False
        if occupancy[i, j]:
            return True
        if not known[i, j]:
            return False
    return True


@dataclass(frozen=True)
class StandoffGoal:
    """A base goal: pose `x, y, yaw` in `map` (m, rad), the path to it, the IK that reaches
    the target from it, the score it won with, and the target point (map xyz) it serves.

    The one base-goal type of the planners (motion/planners.py): `within_reach` False marks a
    pose that only faces the target from farther out (no free pose within the arm's reach was
    found; no path or IK then); `accepted` what `select_standoff`'s costlier check said."""

    x: float
    y: float
    yaw: float
    path: GridPath | None = None
    ik: IKResult | None = None
    score: float = 0.0
    target: NDArray[np.float64] | None = None
    within_reach: bool = True
    accepted: bool | None = None  # select_standoff's `accept` said so (None: not asked)
    body_height: float = 0.0  # the stance the reach was checked in, m from the nominal stand
    approach: NDArray[np.float64] | None = None  # the TCP approach (map, unit) it was chosen for

    def T_map_base(self, height: float | None = None) -> Matrix4:
        """The pose, `base_link` at `height` m above the floor (default: in its stance)."""
        return se2(self.x, self.y, self.yaw, z=B1_STAND_HEIGHT + self.body_height if height is None else height)


@dataclass(frozen=True)
class StandoffSearch:
    """What every standoff search from one robot position on one grid shares: the planner, its
    working grid, the traversal cost and one Dijkstra search from the robot (None: boxed in).
    A grasp standoff search asks `select_standoff` up to 64 times (approaches x stances); each
    built these anew, most of its cost where no pose served."""

    planner: GridPlanner
    grid: SemanticGrid
    cost: NDArray[np.float64]
    search: GridSearch | None


def standoff_search(
    grid: SemanticGrid, robot_xy: NDArray[np.floating], planner: GridPlanner | None = None
) -> StandoffSearch:
    """The shared part of standoff searches from `robot_xy` (map, m) on `grid`."""
    planner = planner or GridPlanner()
    working = planner.working_grid(grid, np.asarray(robot_xy, dtype=np.float64).reshape(1, 2))
    cost = planner.cost_map(working)
    return StandoffSearch(planner, working, cost, planner.search_from(working, robot_xy, cost))


def select_standoff(
    grid: SemanticGrid,
    robot_xy: NDArray[np.floating],
    target: NDArray[np.floating],
    kinematics: Z1Kinematics,
    planner: GridPlanner | None = None,
    standoffs: tuple[float, ...] = (0.55, 0.65, 0.75, 0.85, 1.0, 1.15),
    preferred: float = 0.7,
    n_headings: int = 24,
    approach: NDArray[np.floating] | None = None,
    base_height: float | None = None,
    standoff_weight: float = 2.0,
    ik_options: IKOptions = IKOptions(max_seeds=4),
    footprint_half: tuple[float, float] = B1_FOOTPRINT_HALF,
    footprint_margin: float = 0.05,
    target_weight: float = 1.0,
    max_targets: int = 24,
    accept: Callable[[NDArray[np.float64]], bool] | None = None,
    max_accepts: int = 8,
    approach_window: float | None = None,
    prepared: StandoffSearch | None = None,
) -> StandoffGoal | None:
    """The best standoff pose for working at `target` (map xyz, m), or None if none fits.
    `target` may also be (N, 3) candidate points (e.g. a receptacle's top surface), first the
    preferred one: the arm must reach one of them, each other point costing `target_weight`
    per metre from the first. `approach` (map, unit) is the TCP approach the arm must achieve.
    `accept(T_map_base)`: a costlier check of a pose that passed the position-and-approach IK
    (e.g. the full grasp pose and an arm plan to the pre-grasp), asked of the best
    `max_accepts` such poses in order, skipping poses near one it refused
    (`ACCEPT_SEPARATION`); the first it accepts wins. If it accepts none, the best pose the IK
    allowed is returned with `accepted` False: the check is made with the arm folded and the
    object as seen from here, and a grasp planned again once there (closer, the arm elsewhere)
    has succeeded from such a pose, so a refusal orders the poses and does not forbid them.
    `base_height` (m above the floor) fixes the body's height; by default each target point is
    checked in its stance (`motion.stance.base_height_for`), which the goal records.
    `approach_window` (rad): with an `approach` that travels sideways, keep only the poses
    whose heading (towards the target) is within this of the approach's azimuth, so the
    gripper moves away from the base; the IK would refuse most of the others, one call each.
    `prepared`: `standoff_search(grid, robot_xy, planner)` made once for several searches."""
    targets = np.asarray(target, dtype=np.float64)
    targets = targets.reshape(1, 3) if targets.shape == (3,) else targets
    if targets.ndim != 2 or targets.shape[1] != 3 or len(targets) == 0 or not np.all(np.isfinite(targets)):
        raise ValueError(f"select_standoff.target: need finite (x, y, z) or (N, 3) m, got shape {np.shape(target)}")
    targets = _spread(targets, max_targets)
    shared = prepared or standoff_search(grid, robot_xy, planner)
    planner, grid, cost, search = shared.planner, shared.grid, shared.cost, shared.search
    if search is None:
        return None
    H, W = grid.shape
    window = _approach_window(approach, approach_window)
    candidates = []
    for n, p in enumerate(targets):
        extra = target_weight * float(np.linalg.norm(p[:2] - targets[0, :2]))
        for r in standoffs:
            for k in range(n_headings):
                theta = 2 * np.pi * k / n_headings
                x, y = p[0] + r * np.cos(theta), p[1] + r * np.sin(theta)
                i, j = grid.cell_of(x, y)
                # Unobserved cells are allowed (at their cost): the floor right around the robot
                # is often out of the head camera's view.
                if not (0 <= i < H and 0 <= j < W) or not np.isfinite(cost[i, j]) or not search.reachable((i, j)):
                    continue
                if not sees_target(grid, x, y, p):
                    continue
                yaw = float(np.arctan2(p[1] - y, p[0] - x))
                if window is not None and abs(math.remainder(yaw - window[0], math.tau)) > window[1]:
                    continue
                if not footprint_free(grid, x, y, yaw, footprint_half, footprint_margin):
                    continue
                score = float(search.distance[i, j]) + standoff_weight * abs(r - preferred) + extra
                candidates.append((score, n, x, y, yaw, (i, j)))
    # The arm must reach without hitting itself or the robot's body (the scene is the caller's).
    # Observed ground first: an unobserved cell may lie behind a wall the camera has not seen
    # (beyond the room, reached round the outside through the planner's unknown margin).
    known = np.asarray(grid.known, dtype=bool)
    collision = ArmCollision(kinematics.copy())
    refused: list[tuple[float, float, float]] = []
    fallback: StandoffGoal | None = None
    for score, n, x, y, yaw, cell in sorted(candidates, key=lambda c: (not known[c[5]], c[0], c[1])):
        if _near_any(refused, x, y, yaw):
            continue  # what `accept` refused a step away fails there too: try elsewhere
        p = targets[n]
        height = base_height_for(float(p[2])) if base_height is None else base_height
        ik = reach(
            kinematics,
            se2(x, y, yaw, z=height),
            p,
            approach,
            options=ik_options,
            is_valid=lambda q: not collision.in_collision(q),
        )
        if not ik.success:
            continue
        path = planner.path_from_search(grid, search, cell)
        if path is None:
            continue
        goal = StandoffGoal(x, y, yaw, path, ik, score, p.copy(), body_height=height - B1_STAND_HEIGHT)
        if accept is not None:
            if max_accepts <= 0:
                break
            max_accepts -= 1
            if not accept(goal.T_map_base()):
                refused.append((x, y, yaw))
                fallback = fallback or replace(goal, accepted=False)
                continue
            goal = replace(goal, accepted=True)
        return goal
    return fallback


def _approach_window(approach: NDArray[np.floating] | None, window: float | None) -> tuple[float, float] | None:
    """(azimuth, half width) rad of the headings a sideways `approach` allows, or None (no
    window asked, no approach, or one too steep to have a useful azimuth)."""
    if window is None or approach is None:
        return None
    a = np.asarray(approach, dtype=np.float64)
    if float(np.hypot(a[0], a[1])) < 0.3:
        return None
    return float(np.arctan2(a[1], a[0])), float(window)


ACCEPT_SEPARATION = (0.3, 0.5)
"""m, rad: a candidate pose this close in position and heading to one `accept` refused is skipped
(the best-scored poses crowd together; the arm's limits differ only farther round the target)."""


def _near_any(poses: list[tuple[float, float, float]], x: float, y: float, yaw: float) -> bool:
    d, a = ACCEPT_SEPARATION
    return any(
        np.hypot(x - px, y - py) < d and abs(np.arctan2(np.sin(yaw - pyaw), np.cos(yaw - pyaw))) < a
        for px, py, pyaw in poses
    )


def _spread(points: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """Up to `k` of `points`, the first kept, the rest by farthest-point sampling in xy
    (deterministic, spread over the surface)."""
    if len(points) <= k:
        return points
    chosen = [0]
    d = np.linalg.norm(points[:, :2] - points[0, :2], axis=1)
    for _ in range(k - 1):
        nxt = int(np.argmax(d))
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(points[:, :2] - points[nxt, :2], axis=1))
    return points[chosen]
