"""Turn a base path into B1 velocity commands, replanning when the world changes.

`PathFollower.update(grid, pose)` is called once per tick with the latest perception grid and
the base pose (x, y, yaw in `map`); it returns a `VelocityCommand` (body-frame vx, vy, wz) always
inside the B1's high-level ranges (forward [-0.8, 1.2] m/s, side +-0.25 m/s, yaw +-0.75 rad/s;
the driver clamps too, but a command it would clip is a planning bug).

Control: pure pursuit on the path polyline (a lookahead point `lookahead` m ahead of the
closest point, shortened so its chord stays off lethal cells), turning in place when the heading
error is large, a small sideways correction, slowing towards the goal; within `dock_radius` a
holonomic final approach (position and heading controlled independently, side-stepping), so the
robot settles within `goal_tolerance` without oscillating between "turn to the goal" and "turn
to the heading". The follower replans whenever there is no
path or the grid is a new one (another object or another `stamp`): a new grid may block the path
(a person walked in) or open a cheaper one, and one search costs tens of ms. If no path exists
the command is zero with status "blocked" (and the next grid is tried again).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from motion.grid_planner import GridPath, GridPlanner, segment_cost
from motion.pose_planner import PosePath, PosePlanner, footprint_clear, soften_disc_inflation
from perception.types import SemanticGrid

B1_FORWARD = (-0.8, 1.2)
B1_SIDE = (-0.25, 0.25)
B1_YAW = (-0.75, 0.75)


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True)
class FollowerConfig:
    """Speeds m/s and rad/s, distances m, angles rad. Speeds must lie inside the B1 ranges."""

    cruise_speed: float = 0.6
    max_side: float = 0.2
    max_yaw_rate: float = 0.6
    lookahead: float = 0.6
    goal_tolerance: float = 0.08
    yaw_tolerance: float = 0.05
    min_yaw_rate: float = 0.08
    slow_radius: float = 0.8
    min_speed: float = 0.08
    turn_in_place: float = 0.8
    k_yaw: float = 1.5
    k_side: float = 0.8
    dock_radius: float = 0.4
    k_dock: float = 1.0
    track_lookahead: float = 0.3
    track_turn_span: float = 0.45
    spot_tolerance: float = 0.05
    k_track: float = 2.0
    turn_slowdown: float = 0.15

    def __post_init__(self) -> None:
        if not (0 < self.cruise_speed <= B1_FORWARD[1]):
            raise ValueError(f"FollowerConfig.cruise_speed: {self.cruise_speed} outside (0, {B1_FORWARD[1]}] m/s")
        if not (0 <= self.max_side <= B1_SIDE[1]):
            raise ValueError(f"FollowerConfig.max_side: {self.max_side} outside [0, {B1_SIDE[1]}] m/s")
        if not (0 < self.max_yaw_rate <= B1_YAW[1]):
            raise ValueError(f"FollowerConfig.max_yaw_rate: {self.max_yaw_rate} outside (0, {B1_YAW[1]}] rad/s")


@dataclass(frozen=True)
class VelocityCommand:
    """Body-frame velocity for the B1 (m/s, m/s, rad/s) and what the follower is doing:
    "following", "turning" (to the goal heading), "arrived", "blocked" (no path) or "idle"."""

    vx: float
    vy: float
    wz: float
    status: str
    replanned: bool = False

    @staticmethod
    def stop(status: str, replanned: bool = False) -> "VelocityCommand":
        return VelocityCommand(0.0, 0.0, 0.0, status, replanned)


def clamp_to_b1(vx: float, vy: float, wz: float) -> tuple[float, float, float]:
    """(vx, vy, wz) clipped into the B1 ranges; non-finite values become 0."""
    vals = [0.0 if not np.isfinite(v) else float(v) for v in (vx, vy, wz)]
    return (
        float(np.clip(vals[0], *B1_FORWARD)),
        float(np.clip(vals[1], *B1_SIDE)),
        float(np.clip(vals[2], *B1_YAW)),
    )


def pursuit_command(
    path_xy: NDArray[np.float64],
    pose: tuple[float, float, float],
    config: FollowerConfig,
    goal_yaw: float | None = None,
) -> VelocityCommand:
    """One control step towards the end of the polyline `path_xy` (K, 2) from `pose`; pure."""
    x, y, yaw = pose
    goal = path_xy[-1]
    to_goal = float(np.hypot(goal[0] - x, goal[1] - y))
    c, s = np.cos(yaw), np.sin(yaw)
    if to_goal <= config.dock_radius:
        return _dock(goal, to_goal, (x, y, yaw), config, goal_yaw)
    target = _lookahead_point(path_xy, np.array([x, y]), config.lookahead)
    dx, dy = target[0] - x, target[1] - y
    bx, by = c * dx + s * dy, -s * dx + c * dy  # target in base_link
    err = float(np.arctan2(by, bx))
    wz = float(np.clip(config.k_yaw * err, -config.max_yaw_rate, config.max_yaw_rate))
    if abs(err) > config.turn_in_place:
        return VelocityCommand(*clamp_to_b1(0.0, 0.0, wz), "following")
    speed = config.cruise_speed * min(1.0, max(config.min_speed / config.cruise_speed, to_goal / config.slow_radius))
    vx = speed * float(np.cos(err))
    vy = float(np.clip(config.k_side * by * (speed / config.cruise_speed), -config.max_side, config.max_side))
    return VelocityCommand(*clamp_to_b1(vx, vy, wz), "following")


def _dock(
    goal: NDArray[np.float64],
    to_goal: float,
    pose: tuple[float, float, float],
    config: FollowerConfig,
    goal_yaw: float | None,
) -> VelocityCommand:
    """Final approach: holonomic proportional control of position (the B1 can side-step) and,
    independently, of heading, so reaching the heading never means turning away from the
    position, and a small drift after arriving is corrected without a turn."""
    x, y, yaw = pose
    yaw_err = 0.0 if goal_yaw is None else _wrap(goal_yaw - yaw)
    placed = to_goal <= config.goal_tolerance
    if placed and abs(yaw_err) <= config.yaw_tolerance:
        return VelocityCommand.stop("arrived")
    c, s = np.cos(yaw), np.sin(yaw)
    ex, ey = goal[0] - x, goal[1] - y
    bx, by = c * ex + s * ey, -s * ex + c * ey
    vx = vy = 0.0
    if to_goal > 0.5 * config.goal_tolerance:
        gain = max(config.k_dock, config.min_speed / max(to_goal, 1e-9))
        speed = min(gain * to_goal, config.cruise_speed)
        vx, vy = bx / to_goal * speed, float(np.clip(by / to_goal * speed, -config.max_side, config.max_side))
    wz = float(np.clip(config.k_yaw * yaw_err, -config.max_yaw_rate, config.max_yaw_rate))
    if abs(yaw_err) > config.yaw_tolerance and abs(wz) < config.min_yaw_rate:
        wz = float(np.copysign(config.min_yaw_rate, yaw_err))  # a P term alone stalls short of the tolerance
    return VelocityCommand(*clamp_to_b1(vx, vy, wz), "turning" if placed else "following")


def track_command(
    poses: NDArray[np.float64],
    pose: tuple[float, float, float],
    config: FollowerConfig,
    goal_yaw: float | None = None,
    index: int = 0,
    turn_weight: float = 0.3,
) -> tuple[VelocityCommand, int]:
    """One control step along the footprint-clear pose path `poses` (K, 3) from `pose`; pure.
    Returns the command and the index of the path pose the robot is at (pass it back next
    tick: progress only moves forward along the path, within a window).

    Unlike pursuit, both the position and the heading of the target pose are tracked (the
    B1 side-steps), so the body stays on the poses the planner checked: it turns where the path
    turns in place and enters a doorway straight. The target lies at most `track_lookahead` m
    ahead and never past a turn, so the robot stops at a turning spot, turns, and goes on;
    translation slows while the heading error is large."""
    x, y, yaw = pose
    n = len(poses)
    lo, hi = max(0, index - 5), min(n, index + 40)
    seg = poses[lo:hi]
    d = np.hypot(seg[:, 0] - x, seg[:, 1] - y) + turn_weight * np.abs(
        np.remainder(seg[:, 2] - yaw + np.pi, 2 * np.pi) - np.pi
    )
    i = lo + int(np.argmin(d))
    xy = poses[:, :2]
    steps = np.linalg.norm(np.diff(xy[i:], axis=0), axis=1)
    remaining = float(np.sum(steps)) + float(np.hypot(xy[i, 0] - x, xy[i, 1] - y))
    if remaining <= config.dock_radius and np.all(np.abs(poses[i:, 2] - poses[i, 2]) <= config.track_turn_span):
        to_goal = float(np.hypot(xy[-1, 0] - x, xy[-1, 1] - y))
        return _dock(xy[-1], to_goal, (x, y, yaw), config, goal_yaw if goal_yaw is not None else float(poses[-1, 2])), i
    # The lattice path is straight runs joined by turns in place: the target runs ahead along
    # the current run (same heading) and stops at its end; once there, the next turn step.
    j, along = i, 0.0
    while j + 1 < n and along + steps[j - i] <= config.track_lookahead and abs(poses[j + 1, 2] - poses[i, 2]) < 1e-6:
        along += steps[j - i]
        j += 1
    if j == i and i + 1 < n and float(np.hypot(xy[i, 0] - x, xy[i, 1] - y)) <= config.spot_tolerance:
        j = i + 1
    tx, ty, tyaw = poses[j]
    c, s = np.cos(yaw), np.sin(yaw)
    ex, ey = c * (tx - x) + s * (ty - y), -s * (tx - x) + c * (ty - y)
    eyaw = _wrap(tyaw - yaw)
    wz = float(np.clip(config.k_yaw * eyaw, -config.max_yaw_rate, config.max_yaw_rate))
    speed = config.cruise_speed * min(1.0, max(config.min_speed / config.cruise_speed, remaining / config.slow_radius))
    speed *= float(np.clip(1.0 - abs(eyaw) / config.turn_slowdown, 0.0, 1.0))
    v = config.k_track * np.array([ex, ey])
    norm = float(np.linalg.norm(v))
    if norm > speed:
        v *= speed / norm
    vy = float(np.clip(v[1], -config.max_side, config.max_side))
    return VelocityCommand(*clamp_to_b1(float(v[0]), vy, wz), "following"), i


def _lookahead_point(path: NDArray[np.float64], p: NDArray[np.float64], lookahead: float) -> NDArray[np.float64]:
    """The point `lookahead` m further along the polyline than the point closest to `p`."""
    if len(path) == 1:
        return path[0]
    a, b = path[:-1], path[1:]
    d = b - a
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    t = np.clip(np.sum((p - a) * d, axis=1) / L2, 0.0, 1.0)
    proj = a + t[:, None] * d
    k = int(np.argmin(np.linalg.norm(proj - p, axis=1)))
    remaining = lookahead
    point = proj[k]
    for seg in range(k, len(path) - 1):
        end = path[seg + 1]
        left = float(np.linalg.norm(end - point))
        if left >= remaining:
            return point + (end - point) * (remaining / max(left, 1e-12))
        remaining -= left
        point = end
    return path[-1]


@dataclass
class PathFollower:
    """Drives the base to a goal on the grid; one `update` per tick. State: goal and path."""

    planner: GridPlanner = field(default_factory=GridPlanner)
    config: FollowerConfig = field(default_factory=FollowerConfig)
    goal_tolerance_plan: float = 0.5
    pose_planner: PosePlanner | None = field(default_factory=PosePlanner)

    def __post_init__(self) -> None:
        self.goal: tuple[float, float] | None = None
        self.goal_yaw: float | None = None
        self.path: GridPath | None = None
        self.route: GridPath | None = None
        self.poses: PosePath | None = None
        self._index = 0
        self._stamp: float | None = None
        self._grid: SemanticGrid | None = None
        self._cost: NDArray[np.float64] = np.zeros((1, 1))
        self._work: SemanticGrid | None = None
        self.replans = 0

    def set_goal(self, x: float, y: float, yaw: float | None = None) -> None:
        """New goal (map, m, rad; yaw None = any heading); forgets the old path."""
        if not (np.isfinite(x) and np.isfinite(y)) or (yaw is not None and not np.isfinite(yaw)):
            raise ValueError(f"PathFollower.set_goal: need finite x, y (and yaw), got {(x, y, yaw)}")
        self.goal, self.goal_yaw, self.path, self._grid = (float(x), float(y)), yaw, None, None
        self.route, self.poses = None, None

    def update(self, grid: SemanticGrid, pose: tuple[float, float, float]) -> VelocityCommand:
        """The velocity command for this tick."""
        if len(pose) != 3 or not all(np.isfinite(v) for v in pose):
            raise ValueError(f"PathFollower.update: pose must be finite (x, y, yaw), got {pose}")
        if self.goal is None:
            return VelocityCommand.stop("idle")
        xy = np.array(pose[:2], dtype=np.float64)
        if np.hypot(self.goal[0] - xy[0], self.goal[1] - xy[1]) <= self.config.goal_tolerance:
            return pursuit_command(np.array([self.goal]), pose, self.config, self._final_yaw(grid))
        replanned = False
        if self.path is None or grid is not self._grid or grid.stamp != self._stamp:
            # A new grid may block the path (a person walked in) or open a cheaper one.
            self._grid, self._stamp = grid, grid.stamp
            self._work = self.planner.working_grid(grid, np.array([xy, self.goal]))  # robot may be off the map
            self._cost = self.planner.cost_map(self._work)
            self.path = self.route = self.planner.plan(
                self._work, xy, np.array(self.goal), self.goal_tolerance_plan, self._cost
            )
            self.replans += 1
            replanned = True
            if self.path is None:
                self.poses = None
                return VelocityCommand.stop("blocked", replanned)
            self.poses = self._plan_poses(pose)
        assert self.path is not None
        if self.poses is None and self.pose_planner is not None:
            return VelocityCommand.stop("blocked", replanned)  # the body cannot move off the spot
        if self.poses is not None:
            poses = self.poses.poses.copy()
            if not self.poses.reaches_goal:
                # The body does not fit at the goal now: go as near as it fits. Within
                # `goal_tolerance_plan` that stands in for the goal (as the disc route's nearest
                # free cell does) and ends "arrived"; farther, the robot waits there, "blocked".
                end = poses[-1]
                near_enough = float(np.hypot(end[0] - self.goal[0], end[1] - self.goal[1])) <= self.goal_tolerance_plan
                at_end = float(np.hypot(end[0] - xy[0], end[1] - xy[1])) <= self.config.spot_tolerance
                cmd, self._index = track_command(
                    poses, pose, self.config, float(end[2]), self._index, self._turn_weight()
                )
                if at_end or cmd.status == "arrived":
                    return VelocityCommand.stop("arrived" if near_enough else "blocked", replanned)
                return VelocityCommand(cmd.vx, cmd.vy, cmd.wz, cmd.status, replanned)
            poses[-1, :2] = self.goal  # end on the exact goal (the lattice cell is within 7 cm)
            cmd, self._index = track_command(
                poses, pose, self.config, self._final_yaw(grid), self._index, self._turn_weight()
            )
            return VelocityCommand(cmd.vx, cmd.vy, cmd.wz, cmd.status, replanned)
        points = self.path.points.copy()
        points[-1] = self.goal  # the cell centre is within half a cell; end on the exact goal
        if len(points) == 1:
            points = np.vstack([xy, points])
        config = replace(self.config, lookahead=self._visible_lookahead(self._work, points, xy))
        cmd = pursuit_command(points, pose, config, self.goal_yaw)
        return VelocityCommand(cmd.vx, cmd.vy, cmd.wz, cmd.status, replanned)

    def _final_yaw(self, grid: SemanticGrid) -> float | None:
        """The goal heading, or None (stay as the path ends) where the bare body does not fit at
        the goal at that heading on `grid`. The pose path already ends at the nearest heading
        that fits; turning on to the asked one regardless jammed the body across a 1.1 m lobby
        between two walls (a frontier's view heading), from where no path could start."""
        if self.goal_yaw is None or self.goal is None or self.pose_planner is None:
            return self.goal_yaw
        bare = replace(self.pose_planner.footprint, margin=0.0)
        fits = footprint_clear(grid, np.array([[self.goal[0], self.goal[1], self.goal_yaw]]), bare)[0]
        return self.goal_yaw if fits else None

    def _turn_weight(self) -> float:
        return self.pose_planner.turn_weight if self.pose_planner is not None else 0.3

    def _plan_poses(self, pose: tuple[float, float, float]) -> PosePath | None:
        """The footprint-clear refinement of the disc route (None: the body cannot move, which
        `update` reports as "blocked"). `path` becomes the pose path's polyline, which is what
        the robot drives."""
        if self.pose_planner is None or self.route is None or self._work is None:
            return None
        soft = soften_disc_inflation(self._cost, self._work, self.planner.costs.robot_radius + 1e-6)
        goal = np.array(self.goal)
        poses = self.pose_planner.plan(self._work, soft, self.route.points, pose, goal, self.goal_yaw)
        if poses is None and self.pose_planner.footprint.margin > 0:
            # a tight spot (or a start already touching something): the bare body may still fit
            tight = replace(self.pose_planner, footprint=replace(self.pose_planner.footprint, margin=0.0))
            poses = tight.plan(self._work, soft, self.route.points, pose, goal, self.goal_yaw)
        self._index = 0
        if poses is None:
            return None
        pts = poses.points
        cells = np.array([self._work.cell_of(float(px), float(py)) for px, py in pts], dtype=np.int64)
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) if len(pts) > 1 else 0.0
        self.path = GridPath(cells=cells, points=pts.copy(), cost=poses.cost, length=length)
        return poses

    def _visible_lookahead(self, grid: SemanticGrid, points: NDArray[np.float64], xy: NDArray[np.float64]) -> float:
        """The longest lookahead (up to the configured one) whose chord from the robot stays off
        lethal cells, so pursuit does not cut a corner through an obstacle's footprint."""

        def to_cell(p: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.array(
                [(p[1] - grid.origin_y) / grid.resolution - 0.5, (p[0] - grid.origin_x) / grid.resolution - 0.5]
            )

        H, W = self._cost.shape
        here = np.clip(to_cell(xy), 0, [H - 1, W - 1])
        for fraction in (1.0, 0.7, 0.5, 0.35, 0.25, 0.15):
            L = self.config.lookahead * fraction
            there = np.clip(to_cell(_lookahead_point(points, xy, L)), 0, [H - 1, W - 1])
            if np.isfinite(segment_cost(self._cost, grid.resolution, here, there)):
                return L
        return self.config.lookahead * 0.1
