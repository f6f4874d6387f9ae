"""Affordance-aware shortest paths for the base on the perception `SemanticGrid`.

Cost model (per cell, >= 0, `inf` lethal): the grid's own `cost` (inflated occupancy plus the
semantic affordances perception was asked for, e.g. a lawn costs, a person is lethal) plus this
module's robot-footprint inflation (cells within `robot_radius` of an occupied cell are lethal,
then a cost decaying linearly to zero at `inflation_radius`) plus `unknown_cost` for cells never
observed. Moving between 8-connected neighbours costs step length (m) x (1 + mean cell cost),
so a cost of 1 doubles the price of a metre.

Search: Dijkstra in scipy's compiled `scipy.sparse.csgraph` over the 8-connected grid graph,
i.e. A* with a zero heuristic. We use it rather than writing A* because it is a well-kept,
exact, compiled implementation: a Python heapq A* would expand fewer cells but pays ~100x per
expansion, and the grid packages on PyPI either charge diagonal steps like straight ones or
are not maintained. One search from the robot gives the cost to every cell, which goal selection
and frontier exploration reuse (`GridSearch`). Cost: ~10^2 ms on 400 x 400 (see motion.bench).

Smoothing: greedy line-of-sight shortcutting (galloping + bisection for the farthest shortcut
from each waypoint) that only accepts a straight segment whose
integrated cost is no worse than the grid path it replaces (so it never cuts across a lawn or
a lethal cell to save length).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from perception.types import SemanticGrid

# The other four follow by symmetry. In ascending order of the column offset (+1, W-1, W, W+1),
# which is CSR's order within a row.
_HALF_OFFSETS = ((0, 1), (1, -1), (1, 0), (1, 1))
_NUDGES = np.array([[-0.07, -0.07], [-0.07, 0.07], [0.07, -0.07], [0.07, 0.07]])


class GridPlanningError(ValueError):
    """Bad input to the grid planner (shape, non-finite pose, off-grid point)."""


@dataclass(frozen=True)
class GridCosts:
    """How the base prices the grid. Distances m; costs are extra cost per metre travelled.
    `unknown_margin`: the planner works on the map padded by this much unobserved ground on
    every side (optimistic about the unknown, at `unknown_cost`), so a way round an obstacle or
    a lethal lawn may lead through ground the head camera has not seen yet; replanning on each
    new grid corrects it as the map grows."""

    robot_radius: float = 0.35
    inflation_radius: float = 0.8
    inflation_weight: float = 3.0
    unknown_cost: float = 1.0
    unknown_margin: float = 3.0

    def __post_init__(self) -> None:
        if not (0 <= self.robot_radius <= self.inflation_radius):
            raise GridPlanningError(
                f"GridCosts: need 0 <= robot_radius <= inflation_radius, got {self.robot_radius}, {self.inflation_radius}"
            )
        if self.inflation_weight < 0 or not self.unknown_cost >= 0 or not self.unknown_margin >= 0:
            raise GridPlanningError("GridCosts: inflation_weight, unknown_cost and unknown_margin must be >= 0")


def cover(grid: SemanticGrid, points: NDArray[np.floating], margin: float = 1.0) -> SemanticGrid:
    """`grid` itself if every (x, y) in `points` (K, 2) lies inside it, else a copy padded with
    unknown, unoccupied cells (cost 0; `unknown_cost` still applies) to cover them plus `margin`
    m. The robot may stand outside the mapped area; the copy carries no features."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(pts)):
        raise GridPlanningError(f"cover: points must be finite (x, y) m, got {points!r}")
    H, W = grid.shape
    r = grid.resolution
    x0, y0 = grid.origin_x, grid.origin_y
    if np.all((pts[:, 0] >= x0) & (pts[:, 0] < x0 + W * r) & (pts[:, 1] >= y0) & (pts[:, 1] < y0 + H * r)):
        return grid
    pad = int(np.ceil(margin / r))
    left = max(0, int(np.ceil((x0 - pts[:, 0].min()) / r)) + pad)
    right = max(0, int(np.ceil((pts[:, 0].max() - (x0 + W * r)) / r)) + pad)
    below = max(0, int(np.ceil((y0 - pts[:, 1].min()) / r)) + pad)
    above = max(0, int(np.ceil((pts[:, 1].max() - (y0 + H * r)) / r)) + pad)
    widths = ((below, above), (left, right))
    return SemanticGrid(
        origin_x=x0 - left * r,
        origin_y=y0 - below * r,
        resolution=r,
        occupancy=np.pad(np.asarray(grid.occupancy, bool), widths),
        known=np.pad(np.asarray(grid.known, bool), widths),
        features=np.zeros((H + below + above, W + left + right, 0), np.float32),
        cost=np.pad(np.asarray(grid.cost, np.float32), widths),
        stamp=grid.stamp,
    )


def traversal_cost(grid: SemanticGrid, costs: GridCosts = GridCosts()) -> NDArray[np.float64]:
    """(H, W) cell cost >= 0 with `inf` lethal: the grid's cost + footprint inflation + unknown."""
    base = np.asarray(grid.cost, dtype=np.float64)
    occ = np.asarray(grid.occupancy, dtype=bool)
    if base.shape != occ.shape or base.ndim != 2:
        raise GridPlanningError(f"SemanticGrid: cost {base.shape} and occupancy {occ.shape} must be the same 2-D shape")
    if np.any(np.isnan(base)) or np.any(base < 0):
        raise GridPlanningError("SemanticGrid.cost: must be >= 0 (inf for lethal), found NaN or negative")
    total = base.copy()
    if occ.any():
        dist = ndimage.distance_transform_edt(~occ) * grid.resolution
        total[dist <= costs.robot_radius] = np.inf
        span = max(costs.inflation_radius - costs.robot_radius, 1e-9)
        ramp = np.clip((costs.inflation_radius - dist) / span, 0.0, 1.0) * costs.inflation_weight
        total += ramp
    total[~np.asarray(grid.known, dtype=bool)] += costs.unknown_cost
    return total


@dataclass(frozen=True)
class GridPath:
    """A base path: `cells` (K, 2) (row, col), `points` (K, 2) map xy (m) of the waypoints,
    `cost` its integrated cost, `length` (m)."""

    cells: NDArray[np.int64]
    points: NDArray[np.float64]
    cost: float
    length: float


class GridSearch:
    """All-destination costs from one start cell on a cost map (one Dijkstra run)."""

    def __init__(self, cell_cost: NDArray[np.float64], resolution: float, start: tuple[int, int]) -> None:
        self.cell_cost = cell_cost
        self.resolution = float(resolution)
        H, W = cell_cost.shape
        if not (0 <= start[0] < H and 0 <= start[1] < W):
            raise GridPlanningError(f"GridSearch: start cell {start} is outside the {H}x{W} grid")
        self.start = start
        graph = _grid_graph(cell_cost, self.resolution)
        idx = start[0] * W + start[1]
        dist, pred = dijkstra(graph, directed=False, indices=idx, return_predecessors=True)
        self.distance = dist.reshape(H, W)
        self._pred = pred

    def reachable(self, cell: tuple[int, int]) -> bool:
        return bool(np.isfinite(self.distance[cell]))

    def cells_to(self, goal: tuple[int, int]) -> NDArray[np.int64] | None:
        """Cell path start -> goal, or None if the goal is unreachable."""
        H, W = self.cell_cost.shape
        if not self.reachable(goal):
            return None
        node = goal[0] * W + goal[1]
        start = self.start[0] * W + self.start[1]
        chain = [node]
        while node != start:
            node = int(self._pred[node])
            chain.append(node)
        chain.reverse()
        return np.stack(np.divmod(np.array(chain, dtype=np.int64), W), axis=1)


def _grid_graph(cell_cost: NDArray[np.float64], resolution: float) -> csr_matrix:
    """Undirected 8-connected graph over non-lethal cells; edge = length x (1 + mean cost);
    diagonal steps between two lethal side cells are not edges.

    Each cell holds its (up to) four edges to later cells, written straight into CSR arrays in
    ascending column order: the very matrix `coo_matrix(...).tocsr()` used to give (so the search,
    ties included, is unchanged), without its sort, in about half the time."""
    H, W = cell_cost.shape
    N = H * W
    weights = np.full((H, W, len(_HALF_OFFSETS)), np.inf)
    for k, (di, dj) in enumerate(_HALF_OFFSETS):
        r0, r1 = 0, H - di
        c0, c1 = max(0, -dj), W - max(0, dj)
        ca, cb = cell_cost[r0:r1, c0:c1], cell_cost[r0 + di : r1 + di, c0 + dj : c1 + dj]
        w = np.hypot(di, dj) * resolution * (1.0 + 0.5 * (ca + cb))
        if di and dj:  # no corner cutting: a diagonal step needs both side cells passable
            side = cell_cost[r0 + di : r1 + di, c0:c1] + cell_cost[r0:r1, c0 + dj : c1 + dj]
            w = np.where(np.isfinite(side), w, np.inf)
        weights[r0:r1, c0:c1, k] = w
    weights = weights.reshape(N, len(_HALF_OFFSETS))
    ok = np.isfinite(weights)
    step = np.array([di * W + dj for di, dj in _HALF_OFFSETS])
    cols = (np.arange(N)[:, None] + step[None, :])[ok]
    indptr = np.concatenate([[0], np.cumsum(ok.sum(axis=1))])
    return csr_matrix((weights[ok], cols, indptr), shape=(N, N))


def segment_cost(
    cell_cost: NDArray[np.float64], resolution: float, a: NDArray[np.float64], b: NDArray[np.float64]
) -> float:
    """Integrated cost of the straight segment between cell centres a, b ((row, col) floats),
    sampled every eighth of a cell; `inf` if it touches a lethal
    cell."""
    d = b - a
    n = max(1, int(np.ceil(np.max(np.abs(d)) * 8)))
    t = np.concatenate([[0.0], (np.arange(n) + 0.5) / n, [1.0]])
    pts = a + t[:, None] * d
    H, W = cell_cost.shape
    # Samples are 1/8 cell apart; nudging each by +-0.07 cell per axis reaches every cell the
    # segment touches, including both side cells where it passes a corner (no cutting between
    # two lethal cells), at the price of treating a 0.07-cell graze as a touch.
    nudged = (pts[None, :, :] + _NUDGES[:, None, :] + 0.5).astype(np.int64).reshape(-1, 2)
    np.minimum(np.maximum(nudged, 0), (H - 1, W - 1), out=nudged)
    if not np.all(np.isfinite(cell_cost[nudged[:, 0], nudged[:, 1]])):
        return float("inf")
    ij = (pts + 0.5).astype(np.int64)
    c = cell_cost[ij[:, 0], ij[:, 1]]
    step = np.linalg.norm(d) * resolution / n
    return float(np.sum(step * (1.0 + c[1:-1])))


def _path_cost(cell_cost: NDArray[np.float64], resolution: float, cells: NDArray[np.int64]) -> NDArray[np.float64]:
    """Cumulative cost along a cell path (edge rule of the search)."""
    if len(cells) < 2:
        return np.zeros(len(cells))
    c = cell_cost[cells[:, 0], cells[:, 1]]
    steps = np.linalg.norm(np.diff(cells, axis=0), axis=1) * resolution * (1.0 + 0.5 * (c[:-1] + c[1:]))
    return np.concatenate([[0.0], np.cumsum(steps)])


def smooth(
    cell_cost: NDArray[np.float64], resolution: float, cells: NDArray[np.int64], tolerance: float = 0.02
) -> NDArray[np.int64]:
    """Waypoints of `cells` after line-of-sight shortcutting that never raises the cost by
    more than `tolerance` (fraction) on any replaced stretch."""
    if len(cells) <= 2:
        return cells
    cum = _path_cost(cell_cost, resolution, cells)
    last = len(cells) - 1

    def shortcut_ok(i: int, j: int) -> bool:
        direct = segment_cost(cell_cost, resolution, cells[i].astype(float), cells[j].astype(float))
        return direct <= (cum[j] - cum[i]) * (1 + tolerance) + 1e-9

    out = [0]
    i = 0
    while i < last:
        # Gallop then bisect for the farthest acceptable shortcut: O(log K) checks per waypoint
        # (greedy: acceptability is not monotone along the path, this finds a good one fast).
        good, step = i + 1, 2
        bad = None
        while True:
            j = min(i + step, last)
            if shortcut_ok(i, j):
                good = j
                if j == last:
                    break
                step *= 2
            else:
                bad = j
                break
        if bad is not None:
            while bad - good > 1:
                mid = (good + bad) // 2
                if shortcut_ok(i, mid):
                    good = mid
                else:
                    bad = mid
        out.append(good)
        i = good
    return cells[out]


class GridPlanner:
    """Plans base paths on a `SemanticGrid` between map xy points (m)."""

    def __init__(self, costs: GridCosts = GridCosts(), smoothing: bool = True) -> None:
        self.costs = costs
        self.smoothing = smoothing

    def cost_map(self, grid: SemanticGrid) -> NDArray[np.float64]:
        return traversal_cost(grid, self.costs)

    def working_grid(self, grid: SemanticGrid, points: NDArray[np.floating]) -> SemanticGrid:
        """`grid` padded by `costs.unknown_margin` on every side and covering `points` (K, 2)
        (robot, goal): the grid every search here runs on."""
        H, W = grid.shape
        m = self.costs.unknown_margin
        corners = np.array(
            [
                [grid.origin_x - m, grid.origin_y - m],
                [grid.origin_x + W * grid.resolution + m - 1e-9, grid.origin_y + H * grid.resolution + m - 1e-9],
            ]
        )
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return cover(grid, np.vstack([corners, pts]) if m > 0 else pts, margin=1.0 if m == 0 else 0.0)

    @staticmethod
    def _xy(xy: NDArray[np.floating], where: str) -> NDArray[np.float64]:
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise GridPlanningError(f"{where}: need a finite (x, y) in m, got {xy!r}")
        return p

    def cell(self, grid: SemanticGrid, xy: NDArray[np.floating], where: str) -> tuple[int, int]:
        p = self._xy(xy, where)
        i, j = grid.cell_of(float(p[0]), float(p[1]))
        H, W = grid.shape
        if not (0 <= i < H and 0 <= j < W):
            raise GridPlanningError(f"{where}: ({p[0]:.2f}, {p[1]:.2f}) m is outside the grid")
        return i, j

    def nearest_free(
        self, cost: NDArray[np.float64], cell: tuple[int, int], radius_cells: int
    ) -> tuple[int, int] | None:
        """The finite-cost cell nearest `cell` within `radius_cells`, or None."""
        if np.isfinite(cost[cell]):
            return cell
        H, W = cost.shape
        i0, i1 = max(0, cell[0] - radius_cells), min(H, cell[0] + radius_cells + 1)
        j0, j1 = max(0, cell[1] - radius_cells), min(W, cell[1] + radius_cells + 1)
        window = np.isfinite(cost[i0:i1, j0:j1])
        if not window.any():
            return None
        ii, jj = np.nonzero(window)
        d = (ii + i0 - cell[0]) ** 2 + (jj + j0 - cell[1]) ** 2
        k = int(np.argmin(d))
        if d[k] > radius_cells**2:
            return None
        return int(ii[k] + i0), int(jj[k] + j0)

    def search_from(
        self, grid: SemanticGrid, start_xy: NDArray[np.floating], cost: NDArray[np.float64] | None = None
    ) -> GridSearch | None:
        """One search from the robot's position; None if the robot is boxed in by lethal cells.
        A start inside the inflated footprint moves to the nearest free cell (to escape it).
        The start must lie on `grid` (see `cover`)."""
        cost = self.cost_map(grid) if cost is None else cost
        start = self.cell(grid, start_xy, "GridPlanner.start")
        escape = int(np.ceil(self.costs.inflation_radius / grid.resolution))
        free = self.nearest_free(cost, start, escape)
        if free is None:
            return None
        return GridSearch(cost, grid.resolution, free)

    def plan(
        self,
        grid: SemanticGrid,
        start_xy: NDArray[np.floating],
        goal_xy: NDArray[np.floating],
        goal_tolerance: float = 0.0,
        cost: NDArray[np.float64] | None = None,
    ) -> GridPath | None:
        """Cheapest path start -> goal (map xy, m), or None if there is none. A lethal goal is
        replaced by the nearest free cell within `goal_tolerance` m. `cost`: a precomputed
        `cost_map(grid)` (only used if `grid` needs no padding, see `working_grid`)."""
        covered = self.working_grid(
            grid, np.array([self._xy(start_xy, "GridPlanner.start"), self._xy(goal_xy, "GridPlanner.goal")])
        )
        if covered is not grid:
            grid, cost = covered, None
        cost = self.cost_map(grid) if cost is None else cost
        goal = self.cell(grid, goal_xy, "GridPlanner.goal")
        goal_free = self.nearest_free(cost, goal, int(np.floor(goal_tolerance / grid.resolution)))
        if goal_free is None:
            return None
        search = self.search_from(grid, start_xy, cost)
        if search is None:
            return None
        return self.path_from_search(grid, search, goal_free)

    def path_from_search(self, grid: SemanticGrid, search: GridSearch, goal: tuple[int, int]) -> GridPath | None:
        cells = search.cells_to(goal)
        if cells is None:
            return None
        total = float(search.distance[goal])
        if self.smoothing:
            cells = smooth(search.cell_cost, grid.resolution, cells)
        points = np.array([grid.center_of(int(i), int(j)) for i, j in cells])
        length = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))) if len(points) > 1 else 0.0
        return GridPath(cells=cells, points=points, cost=total, length=length)
