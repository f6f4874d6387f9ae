"""Affordance-aware shortest paths for the base on the perception `SemanticGrid`.

Cost model (per cell, >= 0, `inf` lethal): the grid's own `cost` (inflated occupancy plus the
semantic affordances perception was asked for, e.g. a lawn costs, a person is lethal) plus this
module's robot-footprint inflation (cells within `robot_radius` of an occupied cell are lethal,
then a cost decaying linearly to zero at `inflation_radius`) plus `unknown_cost` for cells never
observed. Moving between 8-connected neighbours costs step length (m) x (1 + mean cell cost),
so a cost of 1 doubles the price of a metre.

Search: Dijkstra in scipy's compiled `scipy.sparse.csgraph` over the 8-connected grid graph,
i.e. A* with a zero heuristic. One search from the robot gives the cost to every cell, which goal
selection and frontier exploration reuse (`GridSearch`). The graph is directed, eight entries per
cell in a layout fixed by the grid's shape (cached per shape, so a search writes only the
weights); scipy's undirected mode would transpose it on every call. We measured the
libraries that offer a compiled grid search on this machine's 400 x 400 bench grids (search
alone, full Dijkstra): scipy 35-60 ms; scikit-image's `MCP_Geometric` 84 ms (its edge rule is ours
but it cannot forbid a diagonal step beside a lethal cell); libtcod (`tcod.path`, 8 per-direction
cost arrays) 143 ms, its A* to the goal 66 ms, and integer costs with 32-bit distances (1e-5
relative error); networkit 60 ms after a 200 ms graph build. None is adopted. A plan's search stops at
its goal's cost (`_bounded_search`) and replans reuse the last graph (`_GraphCache`); a plan is
still 70-180 ms on 400 x 400 at load 2.5-3.6 (see motion.bench).

Smoothing: greedy line-of-sight shortcutting (galloping + bisection for the farthest shortcut
from each waypoint) that only accepts a straight segment whose
integrated cost is no worse than the grid path it replaces (so it never cuts across a lawn or
a lethal cell to save length).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from perception.types import SemanticGrid

# The eight neighbours in ascending order of the column offset (-W-1, -W, -W+1, -1, +1, W-1, W,
# W+1), CSR's order within a row; offsets k and 7 - k are opposite.
_OFFSETS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
# Edges that never exist (off the grid, into or beside a lethal cell) weigh inf; a finite limit keeps
# scipy from queueing their far ends at an infinite distance.
_LIMIT = float(np.finfo(np.float64).max)
_NUDGE = 0.07  # cell; see segment_cost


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
    """Costs from one start cell on a cost map: to every cell (one Dijkstra run), or, given a
    `goal`, to the goal and the cells no dearer than it (a bounded run; `distance` is inf beyond)."""

    def __init__(
        self,
        cell_cost: NDArray[np.float64],
        resolution: float,
        start: tuple[int, int],
        goal: tuple[int, int] | None = None,
    ) -> None:
        self.cell_cost = cell_cost
        self.resolution = float(resolution)
        H, W = cell_cost.shape
        for name, cell in (("start", start), ("goal", goal)):
            if cell is not None and not (0 <= cell[0] < H and 0 <= cell[1] < W):
                raise GridPlanningError(f"GridSearch: {name} cell {cell} is outside the {H}x{W} grid")
        self.start = start
        idx = start[0] * W + start[1]
        with _GRAPHS.lock:  # the graph's weights are the cache's, updated in place by the next search
            graph = _GRAPHS.graph(cell_cost, self.resolution)
            if goal is None:
                dist, pred = dijkstra(graph, directed=True, indices=idx, return_predecessors=True, limit=_LIMIT)
            else:
                dist, pred = _bounded_search(graph, cell_cost, self.resolution, start, goal)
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


@lru_cache(maxsize=4)
def _grid_structure(H: int, W: int) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """CSR `indptr` and `indices` of the directed 8-neighbour graph on an H x W grid: eight entries
    per cell in `_OFFSETS` order, an off-grid neighbour pointing back at the cell (its weight is
    always inf). Depends on the shape only, so replans on grids of one shape share it."""
    N = H * W
    ii, jj = np.divmod(np.arange(N, dtype=np.int64), W)
    cols = np.empty((N, len(_OFFSETS)), np.int32)
    for k, (di, dj) in enumerate(_OFFSETS):
        ni, nj = ii + di, jj + dj
        on = (ni >= 0) & (ni < H) & (nj >= 0) & (nj < W)
        cols[:, k] = np.where(on, ni * W + nj, np.arange(N))
    indptr = np.arange(0, len(_OFFSETS) * N + 1, len(_OFFSETS), dtype=np.int32)
    indices = cols.reshape(-1)
    indptr.setflags(write=False)  # shared by every graph of this shape
    indices.setflags(write=False)
    return indptr, indices


def _fill_weights(cell_cost: NDArray[np.float64], resolution: float, weights: NDArray[np.float64]) -> None:
    """Write into `weights` (H, W, 8) the cost (m) of each cell's step in each of `_OFFSETS`:
    length x (1 + mean cost), inf off the grid, into a lethal cell and for a diagonal step beside
    one (no corner cutting: both side cells must be passable). Each edge is computed once, for
    the step to the later cell, and written for both directions."""
    H, W = cell_cost.shape
    weights.fill(np.inf)
    passable = np.isfinite(cell_cost)
    for k in range(4, 8):  # (0, 1), (1, -1), (1, 0), (1, 1); 7 - k is the way back
        di, dj = _OFFSETS[k]
        r1, c0, c1 = H - di, max(0, -dj), W - max(0, dj)
        w = cell_cost[0:r1, c0:c1] + cell_cost[di : r1 + di, c0 + dj : c1 + dj]
        w *= 0.5
        w += 1.0
        w *= np.hypot(di, dj) * resolution
        if di and dj:
            w[~(passable[di : r1 + di, c0:c1] & passable[0:r1, c0 + dj : c1 + dj])] = np.inf
        weights[0:r1, c0:c1, k] = w
        weights[di : r1 + di, c0 + dj : c1 + dj, 7 - k] = w


class _GraphCache:
    """The last search's graph and the cost map it was built from. A replan on a cost map of the
    same shape and resolution (the follower's, on each new grid) rewrites only the weights of
    the cells within one cell of a change: around each changed cell when there are few, over
    their bounding box otherwise, everywhere when that box covers a quarter of the map; an
    unchanged map reuses the graph as it is. Hold `lock` while the graph is in use."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self._key: tuple[int, int, float] | None = None
        self._cost = np.zeros((0, 0))
        self._weights = np.zeros((0, 0, len(_OFFSETS)))
        self.rewritten = 0
        """Cells whose weights the last `graph` call wrote (H * W for a full build)."""

    def graph(self, cell_cost: NDArray[np.float64], resolution: float) -> csr_matrix:
        H, W = cell_cost.shape
        key = (H, W, float(resolution))
        cell_cost = np.asarray(cell_cost, dtype=np.float64)
        if key != self._key:
            self._key, self._cost = key, cell_cost.copy()
            self._weights = np.empty((H, W, len(_OFFSETS)))
            _fill_weights(self._cost, resolution, self._weights)
            self.rewritten = H * W
        else:
            changed = np.argwhere(cell_cost != self._cost)  # inf == inf: a lethal cell stays unchanged
            self.rewritten = 0
            if len(changed):
                self._cost[...] = cell_cost
                (r0, c0), (r1, c1) = changed.min(axis=0), changed.max(axis=0) + 1
                if (r1 - r0) * (c1 - c0) * 4 > H * W and len(changed) > _FEW_CHANGES:
                    _fill_weights(self._cost, resolution, self._weights)
                    self.rewritten = H * W
                elif len(changed) > _FEW_CHANGES:
                    self.rewritten = self._rewrite(resolution, r0, r1, c0, c1)
                else:  # a person stepped in, a few cells flipped: around each cell
                    self.rewritten = sum(self._rewrite(resolution, i, i + 1, j, j + 1) for i, j in changed)
        indptr, indices = _grid_structure(H, W)
        return csr_matrix((self._weights.reshape(-1), indices, indptr), shape=(H * W, H * W))

    def _rewrite(self, resolution: float, r0: int, r1: int, c0: int, c1: int) -> int:
        """Rewrite the weights of the cells within one of rows r0:r1, columns c0:c1 (a cell's steps
        depend on its neighbours' costs only), from a window one wider so that their neighbours
        lie in it; returns how many cells were rewritten."""
        H, W = self._cost.shape
        a0, a1, b0, b1 = max(0, r0 - 2), min(H, r1 + 2), max(0, c0 - 2), min(W, c1 + 2)
        p0, p1, q0, q1 = max(0, r0 - 1), min(H, r1 + 1), max(0, c0 - 1), min(W, c1 + 1)
        local = np.empty((a1 - a0, b1 - b0, len(_OFFSETS)))
        _fill_weights(self._cost[a0:a1, b0:b1], resolution, local)
        self._weights[p0:p1, q0:q1] = local[p0 - a0 : p1 - a0, q0 - b0 : q1 - b0]
        return (p1 - p0) * (q1 - q0)


_FEW_CHANGES = 16  # changed cells patched one by one (a 5 x 5 window each)
_GRAPHS = _GraphCache()


def _bounded_search(
    graph: csr_matrix, cell_cost: NDArray[np.float64], resolution: float, start: tuple[int, int], goal: tuple[int, int]
) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Dijkstra from `start` that settles only the cells within a cost limit, raised until the
    goal is settled or the start's component is exhausted (goal unreachable). Exact: every cell
    on a cheapest path to the goal costs no more than the goal. The first limit is 1.5 x the
    octile distance (a lower bound: a step costs at least its length) + 0.5; each retry doubles
    it, so the retries cost at most about a third more than the last run."""
    H, W = cell_cost.shape
    di, dj = abs(goal[0] - start[0]), abs(goal[1] - start[1])
    octile = resolution * (max(di, dj) + (np.sqrt(2.0) - 1.0) * min(di, dj))
    limit = 1.5 * octile + 0.5
    passable = np.isfinite(cell_cost)
    idx, goal_idx = start[0] * W + start[1], goal[0] * W + goal[1]
    while True:
        dist, pred = dijkstra(graph, directed=True, indices=idx, return_predecessors=True, limit=limit)
        if np.isfinite(dist[goal_idx]) or limit >= _LIMIT:
            return dist, pred
        reached = np.isfinite(dist).reshape(H, W)
        # Any passable cell beside a reached one lies past the limit; none: all reached (the
        # 8-connected moves allowed never leave the 4-connected component).
        border = np.zeros_like(reached)
        border[1:] |= reached[:-1]
        border[:-1] |= reached[1:]
        border[:, 1:] |= reached[:, :-1]
        border[:, :-1] |= reached[:, 1:]
        if not np.any(border & passable & ~reached):
            return dist, pred
        limit = min(2.0 * limit, _LIMIT)


def segment_cost(
    cell_cost: NDArray[np.float64], resolution: float, a: NDArray[np.float64], b: NDArray[np.float64]
) -> float:
    """Integrated cost of the straight segment between cell centres a, b ((row, col) floats),
    sampled every eighth of a cell; `inf` if it touches a lethal
    cell."""
    d = b - a
    n = max(1, int(np.ceil(np.max(np.abs(d)) * 8)))
    t = np.concatenate([[0.0], (np.arange(n) + 0.5) / n, [1.0]])
    pi = a[0] + t * d[0]
    pj = a[1] + t * d[1]
    H, W = cell_cost.shape
    flat = cell_cost.reshape(-1)
    # Samples are 1/8 cell apart; nudging each by +-0.07 cell per axis reaches every cell the
    # segment touches, including both side cells where it passes a corner (no cutting between
    # two lethal cells), at the price of treating a 0.07-cell graze as a touch.
    rows = np.empty((2, 1, len(t)), np.int64)
    cols = np.empty((1, 2, len(t)), np.int64)
    rows[0, 0], rows[1, 0] = (pi - _NUDGE) + 0.5, (pi + _NUDGE) + 0.5  # truncates
    cols[0, 0], cols[0, 1] = (pj - _NUDGE) + 0.5, (pj + _NUDGE) + 0.5
    np.minimum(np.maximum(rows, 0, out=rows), H - 1, out=rows)
    np.minimum(np.maximum(cols, 0, out=cols), W - 1, out=cols)
    rows *= W
    touched = flat.take(rows + cols)
    if not np.all(np.isfinite(touched)):
        return float("inf")
    c = flat.take((pi[1:-1] + 0.5).astype(np.int64) * W + (pj[1:-1] + 0.5).astype(np.int64))
    step = np.linalg.norm(d) * resolution / n
    return float(np.sum(step * (1.0 + c)))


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
        self,
        grid: SemanticGrid,
        start_xy: NDArray[np.floating],
        cost: NDArray[np.float64] | None = None,
        goal: tuple[int, int] | None = None,
    ) -> GridSearch | None:
        """One search from the robot's position; None if the robot is boxed in by lethal cells.
        A start inside the inflated footprint moves to the nearest free cell (to escape it).
        The start must lie on `grid` (see `cover`). `goal` (a cell): search only as far as it
        (see `GridSearch`)."""
        cost = self.cost_map(grid) if cost is None else cost
        start = self.cell(grid, start_xy, "GridPlanner.start")
        escape = int(np.ceil(self.costs.inflation_radius / grid.resolution))
        free = self.nearest_free(cost, start, escape)
        if free is None:
            return None
        return GridSearch(cost, grid.resolution, free, goal)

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
        search = self.search_from(grid, start_xy, cost, goal_free)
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
