"""Frontier exploration on the `SemanticGrid`: where to look next.

A frontier cell is a known, unoccupied cell with an unknown 8-neighbour. Frontier cells are
grouped into 8-connected clusters (scipy.ndimage.label); clusters smaller than `min_cells` are
noise. Each cluster's goal is its reachable cell nearest the cluster centroid; the next-best
frontier maximises min(size, `size_cap`) / (path cost + `cost_offset` + `home_weight` x the
goal's distance from `home`, where the exploring began), with path costs from one Dijkstra
search from the robot. Size over cost is the classic information-per-effort trade-off; the cap
and the pull home keep it in the rooms it started in. Uncapped, the open floor seen through an
outer door is the largest frontier of all, and every step out onto it opens a larger one: in
procedural worlds the robot left its room and explored the floor outside for its whole budget
while the furniture it was sent for stood in the next room, through an inner door. The goal
heading faces the cluster's unknown side, so the head camera looks into it. A goal must leave room for the B1's
rectangular body (at some heading), not only for the planner's disc.

The exploring skill calls `next_frontier` until its targets are seen or it returns None
(`coverage` tells how much of the area is observed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from motion.grid_planner import GridPath, GridPlanner, cover
from motion.pose_planner import footprint_clear
from perception.types import SemanticGrid

_EIGHT = np.ones((3, 3), dtype=bool)
SIZE_CAP = 40
"""Frontier cells (2 m of frontier at the 5 cm grid: twice a doorway's width) beyond which a
larger frontier counts no more: a doorway into the next room and the open floor beyond an
outer door then weigh alike, and the nearer wins."""
HOME_WEIGHT = 1.0
"""Cost (per m) of a frontier goal's distance from where the exploring began, beside its path
cost from the robot: each step out through a door is then paid for twice."""


@dataclass(frozen=True)
class FrontierGoal:
    """Next place to look: pose (x, y, yaw) in `map` (m, rad), the frontier's size (cells),
    the path there and the utility it won with."""

    x: float
    y: float
    yaw: float
    size: int
    path: GridPath
    utility: float


def frontier_cells(grid: SemanticGrid) -> NDArray[np.bool_]:
    """(H, W) mask of known free cells bordering unknown cells."""
    known = np.asarray(grid.known, dtype=bool)
    free = known & ~np.asarray(grid.occupancy, dtype=bool)
    unknown_near = ndimage.binary_dilation(~known, structure=_EIGHT)
    return free & unknown_near


def coverage(grid: SemanticGrid, area: NDArray[np.bool_] | None = None) -> float:
    """Fraction of `area` (default the whole grid) that has been observed, in [0, 1]."""
    known = np.asarray(grid.known, dtype=bool)
    mask = np.ones_like(known) if area is None else np.asarray(area, dtype=bool)
    total = int(mask.sum())
    return 1.0 if total == 0 else float((known & mask).sum()) / total


def _body_fits_nearest(
    grid: SemanticGrid, ii: NDArray[np.int64], jj: NDArray[np.int64], centre: tuple[float, float], tries: int = 24
) -> tuple[int, int] | None:
    """Of the candidate cells, the one nearest `centre` where the B1's body fits at some
    heading (the disc-free cells along a wall may leave no room for a 1 m body); None if none
    of the `tries` nearest does."""
    order = np.argsort((ii - centre[0]) ** 2 + (jj - centre[1]) ** 2)[:tries]
    thetas = np.linspace(0.0, np.pi, 8, endpoint=False)  # the body is symmetric under a half turn
    for k in order:
        x, y = grid.center_of(int(ii[k]), int(jj[k]))
        if footprint_clear(grid, np.column_stack([np.full(8, x), np.full(8, y), thetas])).any():
            return int(ii[k]), int(jj[k])
    return None


def next_frontier(
    grid: SemanticGrid,
    robot_xy: NDArray[np.floating],
    planner: GridPlanner | None = None,
    min_cells: int = 5,
    cost_offset: float = 1.0,
    exclude: list[tuple[float, float]] | None = None,
    exclude_radius: float = 0.5,
    home: NDArray[np.floating] | None = None,
    home_weight: float = HOME_WEIGHT,
    size_cap: int = SIZE_CAP,
) -> FrontierGoal | None:
    """The next-best reachable frontier goal, or None if none is left (area covered or the
    rest unreachable). `exclude`: map xy of goals already tried (e.g. failed), skipped within
    `exclude_radius` m. `home`: map xy where the exploring began (None: no pull home)."""
    planner = planner or GridPlanner()
    # Only cover the robot (not the planner's unknown margin): padding every side with unknown
    # ground would put a frontier along the whole map edge and exploration would never end.
    grid = cover(grid, np.asarray(robot_xy, dtype=np.float64).reshape(1, 2))
    front = frontier_cells(grid)
    if not front.any():
        return None
    cost = planner.cost_map(grid)
    search = planner.search_from(grid, robot_xy, cost)
    if search is None:
        return None
    labels, n = ndimage.label(front, structure=_EIGHT)
    known = np.asarray(grid.known, dtype=bool)
    best: tuple[float, tuple[int, int], int, float] | None = None
    for label in range(1, n + 1):
        ii, jj = np.nonzero(labels == label)
        if len(ii) < min_cells:
            continue
        ok = np.isfinite(search.distance[ii, jj]) & np.isfinite(cost[ii, jj])
        if not ok.any():
            continue
        ci, cj = ii.mean(), jj.mean()
        cand_i, cand_j = ii[ok], jj[ok]
        cell = _body_fits_nearest(grid, cand_i, cand_j, (ci, cj))
        if cell is None:
            continue
        x, y = grid.center_of(*cell)
        if exclude and any(np.hypot(x - ex, y - ey) < exclude_radius for ex, ey in exclude):
            continue
        away = 0.0 if home is None else float(np.hypot(x - float(home[0]), y - float(home[1])))
        utility = min(len(ii), size_cap) / (float(search.distance[cell]) + cost_offset + home_weight * away)
        # Face the unknown cells around the frontier.
        i0, i1 = max(0, cell[0] - 5), cell[0] + 6
        j0, j1 = max(0, cell[1] - 5), cell[1] + 6
        ui, uj = np.nonzero(~known[i0:i1, j0:j1])
        yaw = float(np.arctan2(ui.mean() + i0 - cell[0], uj.mean() + j0 - cell[1])) if len(ui) else 0.0
        if best is None or utility > best[0]:
            best = (utility, cell, len(ii), yaw)
    if best is None:
        return None
    utility, cell, size, yaw = best
    path = planner.path_from_search(grid, search, cell)
    if path is None:
        return None
    x, y = grid.center_of(*cell)
    return FrontierGoal(x, y, yaw, size, path, utility)
