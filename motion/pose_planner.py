"""Footprint-aware base paths: a search over (x, y, heading) along the grid planner's route.

The grid planner (`motion.grid_planner`) treats the base as a disc of `robot_radius` (0.35 m),
but the B1's body is a 1.0 x 0.5 m rectangle (half-length 0.5 m): a disc-free path can still
put the body's corners into a door jamb wherever the body is not aligned with the path, e.g.
when it cuts diagonally into a narrow entrance. This module refines the disc path into a
sequence of base poses (x, y, yaw) at each of which the B1's rectangle (plus `margin`) covers no
occupied cell, joined by moves the B1 makes: translations (forward or backward cheap,
side-stepping dearer, reversing a little dearer since the head camera looks forward) and turns
in place of one heading step. The result turns on the spot where the body has room and enters a
doorway straight.

Search: Dijkstra (scipy's compiled csgraph) on a coarse lattice (`resolution`, `headings`
directions) restricted to a corridor of `corridor` m around the disc path, so one search costs
tens of ms and can run on every replan. Writing this lattice search ourselves rather than using
OMPL: OMPL's sampling planners give random, non-repeatable paths on every replan and need a
validity callback per state from Python; the lattice is exact on the grid, deterministic and
vectorised. Cell costs (lawn, inflation ramp) come from the grid planner's cost map so the pose
path keeps the same preferences; the disc inflation's *lethal* band is replaced by the exact
footprint test (the footprint decides what fits, the ramp still keeps paths centred).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import fft as sp_fft
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from drivers import b1_model
from perception.types import SemanticGrid

B1_BODY_HALF = b1_model.FOOTPRINT_HALF
"""Half length and half width (m) of the B1 body about `base_link` (as `motion.base_goal`)."""

_MOVES = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))  # (di, dj)


@dataclass(frozen=True)
class BodyFootprint:
    """The base's rectangle in `base_link` (m): half extents and a clearance `margin`."""

    half_length: float = B1_BODY_HALF[0]
    half_width: float = B1_BODY_HALF[1]
    margin: float = 0.04

    def __post_init__(self) -> None:
        if not (self.half_length > 0 and self.half_width > 0 and self.margin >= 0):
            raise ValueError(f"BodyFootprint: need half extents > 0 and margin >= 0, got {self}")

    def sample_points(self, spacing: float) -> NDArray[np.float64]:
        """(P, 2) body-frame points covering the padded rectangle, edges included, at most
        `spacing` m apart (nothing wider than `spacing` fits between them)."""
        hx, hy = self.half_length + self.margin, self.half_width + self.margin
        nx, ny = max(2, int(np.ceil(2 * hx / spacing)) + 1), max(2, int(np.ceil(2 * hy / spacing)) + 1)
        u, v = np.meshgrid(np.linspace(-hx, hx, nx), np.linspace(-hy, hy, ny))
        return np.column_stack([u.ravel(), v.ravel()])


def footprint_clear(
    grid: SemanticGrid, poses: NDArray[np.floating], footprint: BodyFootprint = BodyFootprint()
) -> NDArray[np.bool_]:
    """(N,) True where the body at pose (x, y, yaw) (N, 3) covers no occupied cell. Ground off
    the grid counts as clear (unobserved, like the planner's padding)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    pts = footprint.sample_points(grid.resolution / 2)  # rotated, points 1/sqrt(2) cell apart could straddle a cell
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    px = poses[:, 0:1] + c * pts[None, :, 0] - s * pts[None, :, 1]
    py = poses[:, 1:2] + s * pts[None, :, 0] + c * pts[None, :, 1]
    return ~_hits(grid, px, py).any(axis=1)


def soften_disc_inflation(
    cell_cost: NDArray[np.float64], grid: SemanticGrid, band: float, band_cost: float = 4.0
) -> NDArray[np.float64]:
    """`cell_cost` with the lethal cells that lie within `band` m of an occupied cell (the disc
    inflation, which the footprint test replaces) made `band_cost` instead; lethal cells farther
    from any obstacle (a person's safety zone) stay lethal."""
    occ = np.asarray(grid.occupancy, dtype=bool)
    out = np.array(cell_cost, dtype=np.float64, copy=True)
    if not occ.any():
        return out
    near = ndimage.distance_transform_edt(~occ) * grid.resolution <= band
    out[near & np.isinf(out)] = band_cost
    return out


def _hits(grid: SemanticGrid, px: NDArray[np.float64], py: NDArray[np.float64]) -> NDArray[np.bool_]:
    occ = np.asarray(grid.occupancy, dtype=bool)
    H, W = occ.shape
    i = np.floor((py - grid.origin_y) / grid.resolution).astype(np.int64)
    j = np.floor((px - grid.origin_x) / grid.resolution).astype(np.int64)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    hit = np.zeros(px.shape, dtype=bool)
    hit[inside] = occ[i[inside], j[inside]]
    return hit


@dataclass(frozen=True)
class PosePath:
    """Base poses (K, 3) (x, y, yaw) in `map` (m, rad, yaw unwrapped along the path) from the
    robot to the goal, or towards it as far as the body fits (`reaches_goal` False); consecutive
    poses differ by one lattice move; `cost` as searched."""

    poses: NDArray[np.float64]
    cost: float
    reaches_goal: bool = True

    @property
    def points(self) -> NDArray[np.float64]:
        return self.poses[:, :2]


@dataclass(frozen=True)
class PosePlanner:
    """Refines a disc path into footprint-clear base poses on the grid's own cells. Distances
    m, angles rad. `turn_weight`: cost (m) per rad turned in place; `side_penalty`: extra cost
    factor for a purely sideways step; `reverse_penalty`: extra factor for stepping backwards;
    `zone_penalty`, `unseen_penalty`: extra cost per metre (per 1/0.3 rad turned) while the
    body reaches into a lethal zone, over unobserved ground."""

    footprint: BodyFootprint = BodyFootprint()
    headings: int = 16
    corridor: float = 0.8
    turn_weight: float = 0.3
    side_penalty: float = 1.5
    reverse_penalty: float = 1.0
    zone_penalty: float = 10.0
    unseen_penalty: float = 2.0
    escape: float = 0.8

    def __post_init__(self) -> None:
        if self.headings < 4 or self.corridor <= 0:
            raise ValueError(f"PosePlanner: need headings >= 4 and corridor > 0, got {self}")

    def plan(
        self,
        grid: SemanticGrid,
        cell_cost: NDArray[np.float64],
        route_xy: NDArray[np.floating],
        start_pose: tuple[float, float, float],
        goal_xy: NDArray[np.floating],
        goal_yaw: float | None = None,
    ) -> PosePath | None:
        """Footprint-clear poses from `start_pose` to `goal_xy` near the disc path `route_xy`
        (K, 2) map xy, pricing cells by `cell_cost` (H, W) (the grid planner's cost map of
        `grid`, see `soften_disc_inflation`); where the body does not fit at the goal, the path
        ends at the nearest pose it reaches (`reaches_goal` False); None if it cannot move.
        A start pose already touching an obstacle (pressed against a wall) may move off it, a
        start inside a lethal zone may leave it; the goal is reached at the heading bin of
        `goal_yaw` where the body fits there."""
        K = self.headings
        thetas = 2 * np.pi * np.arange(K) / K
        lattice = _Lattice(grid, np.asarray(route_xy, dtype=np.float64), start_pose[:2], goal_xy, self.corridor)
        # The body keeps off obstacles (+ margin) always. Lethal ground (a person's safety zone)
        # keeps the centre out, as on the disc route, and the body pays `zone_penalty` per metre
        # for reaching into it, so it goes round where it can; within `escape` m of the start
        # (a person walked up to the robot) the centre may cross it too, dearly, to get out.
        occupied = lattice.configuration_space(
            np.asarray(grid.occupancy, dtype=bool), grid.resolution, self.footprint, thetas
        )
        in_zone = lattice.configuration_space(np.isinf(cell_cost), grid.resolution, self.footprint, thetas)
        cost = cell_cost[lattice.cells[:, 0], lattice.cells[:, 1]]
        centres = np.column_stack(
            [
                grid.origin_x + (lattice.cells[:, 1] + 0.5) * grid.resolution,
                grid.origin_y + (lattice.cells[:, 0] + 0.5) * grid.resolution,
            ]
        )
        near_start = np.hypot(centres[:, 0] - start_pose[0], centres[:, 1] - start_pose[1]) <= self.escape
        free = ~occupied & (np.isfinite(cost) | near_start)[:, None]
        node_cost = np.where(np.isfinite(cost), cost, 0.0)[:, None] + self.zone_penalty * (
            in_zone | ~np.isfinite(cost)[:, None]
        )
        # A body reaching over unobserved ground may meet a wall the camera has not seen (the
        # one behind the robot at the start): turn where the ground around is known, if near.
        unseen = lattice.configuration_space(
            ~np.asarray(grid.known, dtype=bool), grid.resolution, self.footprint, thetas
        )
        node_cost = node_cost + self.unseen_penalty * unseen
        touching = _under_body(grid, start_pose, self.footprint)
        if touching.any():
            # Pressed against something: near the start, poses that touch nothing but what the
            # body touches already are allowed (dearly), so it can slide off the contact.
            off = lattice.configuration_space(
                np.asarray(grid.occupancy, dtype=bool) & ~touching, grid.resolution, self.footprint, thetas
            )
            slide = ~off & near_start[:, None] & occupied
            free |= slide
            node_cost = node_cost + self.zone_penalty * slide
        k0 = int(round(start_pose[2] / (2 * np.pi / K))) % K
        m0, mg = lattice.index_of(grid, start_pose[:2]), lattice.index_of(grid, goal_xy)
        if m0 < 0 or mg < 0:
            return None
        free[m0, k0] = True  # the robot is where it is: let it move off a contact
        graph = self._graph(
            lattice,
            free,
            node_cost,
            thetas,
            grid.resolution,
            np.isfinite(cell_cost) | _on_grid(near_start, lattice, cell_cost.shape),
        )
        dist, pred = dijkstra(graph, directed=True, indices=m0 * K + k0, return_predecessors=True)
        goal_costs = dist[mg * K : mg * K + K]
        reaches = bool(np.any(np.isfinite(goal_costs)))
        if reaches:
            # Arrive at the goal heading where the body can (the final turn then is small);
            # else at the cheapest heading (the follower's final approach turns the rest).
            k_goal = int(np.argmin(goal_costs))
            if goal_yaw is not None:
                k_yaw = int(round(goal_yaw / (2 * np.pi / K))) % K
                if np.isfinite(goal_costs[k_yaw]):
                    k_goal = k_yaw
            node = mg * K + k_goal
        else:
            # The body does not fit at the goal (a person stands there): as near as it safely
            # gets, never into them; the caller decides what to do there.
            reached = np.isfinite(dist.reshape(-1, K)).any(axis=1)
            gap = np.hypot(centres[:, 0] - goal_xy[0], centres[:, 1] - goal_xy[1])
            gap[~reached] = np.inf
            m_best = int(np.argmin(gap))
            if not np.isfinite(gap[m_best]):
                return None
            node = m_best * K + int(np.argmin(dist[m_best * K : m_best * K + K]))
        chain = [node]
        while node != m0 * K + k0:
            node = int(pred[node])
            chain.append(node)
        chain.reverse()
        m_idx, k_idx = np.divmod(np.array(chain), K)
        xy = np.array([grid.center_of(int(i), int(j)) for i, j in lattice.cells[m_idx]])
        xy[0] = start_pose[:2]
        yaw = np.unwrap(thetas[k_idx])
        yaw += np.round((start_pose[2] - yaw[0]) / (2 * np.pi)) * 2 * np.pi  # continuous with the robot's yaw
        return PosePath(np.column_stack([xy, yaw]), float(dist[chain[-1]]), reaches)

    def _graph(
        self,
        lattice: "_Lattice",
        free: NDArray[np.bool_],
        cost: NDArray[np.float64],
        thetas: NDArray[np.float64],
        res: float,
        passable: NDArray[np.bool_],
    ) -> coo_matrix:
        """Directed lattice graph; `cost` (M, K) per node, `passable` (H, W) for corner cutting."""
        K = self.headings
        M = len(free)
        rows, cols, weights = [], [], []
        nodes = np.arange(M)
        for di, dj in _MOVES:
            nb = lattice.neighbour(di, dj)  # (M,) index or -1
            ok_cell = nb >= 0
            if di and dj:  # no cutting between two lethal cells' corners
                ok_cell &= lattice.passable_beside(passable, di, dj)
            a, b = nodes[ok_cell], nb[ok_cell]
            step = float(np.hypot(di, dj)) * res
            rel = thetas - np.arctan2(di, dj)  # heading relative to the direction of travel (rows are y)
            factor = 1.0 + self.side_penalty * np.abs(np.sin(rel)) + self.reverse_penalty * (np.cos(rel) < -1e-6)
            for k in range(K):
                ok = free[a, k] & free[b, k]
                aa, bb = a[ok], b[ok]
                rows.append(aa * K + k)
                cols.append(bb * K + k)
                weights.append(step * factor[k] * (1.0 + 0.5 * (cost[aa, k] + cost[bb, k])))
        turn = self.turn_weight * 2 * np.pi / K
        k = np.arange(K)
        for dk in (1, -1):
            m, kk = np.nonzero(free & free[:, (k + dk) % K])
            rows.append(m * K + kk)
            cols.append(m * K + (kk + dk) % K)
            weights.append(turn * (1.0 + 0.5 * (cost[m, kk] + cost[m, (kk + dk) % K])))
        n = M * K
        return coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def body_cells(footprint: BodyFootprint, theta: float, res: float, reach: int) -> NDArray[np.bool_]:
    """(2 reach + 1,)^2 mask of the cells (offsets from the centre cell, rows y) that the padded
    body at heading `theta` overlaps, by the separating-axis test of each cell square against the
    rectangle (exact, so no sampling gap lets a thin obstacle slip between points)."""
    a, b = footprint.half_length + footprint.margin, footprint.half_width + footprint.margin
    h = res / 2
    c, s = abs(np.cos(theta)), abs(np.sin(theta))
    di, dj = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    qx, qy = dj * res, di * res
    u = qx * np.cos(theta) + qy * np.sin(theta)
    v = -qx * np.sin(theta) + qy * np.cos(theta)
    eps = 1e-9  # touching along an edge is not overlapping
    return (
        (np.abs(qx) < h + a * c + b * s - eps)
        & (np.abs(qy) < h + a * s + b * c - eps)
        & (np.abs(u) < a + h * (c + s) - eps)
        & (np.abs(v) < b + h * (c + s) - eps)
    )


def _under_body(grid: SemanticGrid, pose: tuple[float, float, float], footprint: BodyFootprint) -> NDArray[np.bool_]:
    """(H, W) the occupied cells the body at `pose` covers."""
    pts = footprint.sample_points(grid.resolution / 2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    px, py = pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]
    H, W = grid.shape
    i = np.floor((py - grid.origin_y) / grid.resolution).astype(np.int64)
    j = np.floor((px - grid.origin_x) / grid.resolution).astype(np.int64)
    ok = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    out = np.zeros((H, W), dtype=bool)
    out[i[ok], j[ok]] = True
    return out & np.asarray(grid.occupancy, dtype=bool)


def _on_grid(mask: NDArray[np.bool_], lattice: "_Lattice", shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """The lattice cells' (M,) `mask` as an (H, W) grid mask."""
    out = np.zeros(shape, dtype=bool)
    out[lattice.cells[:, 0], lattice.cells[:, 1]] = mask
    return out


class _Lattice:
    """The grid cells within `corridor` m of the route, start and goal (rows `cells` (M, 2))."""

    def __init__(self, grid: SemanticGrid, route: NDArray[np.float64], start_xy, goal_xy, corridor: float) -> None:
        res = grid.resolution
        H, W = grid.shape
        pts = np.vstack(
            [_densify(route.reshape(-1, 2), res / 2), np.reshape(start_xy, (1, 2)), np.reshape(goal_xy, (1, 2))]
        )
        ij = np.column_stack(
            [np.floor((pts[:, 1] - grid.origin_y) / res), np.floor((pts[:, 0] - grid.origin_x) / res)]
        ).astype(np.int64)
        ij = ij[(ij[:, 0] >= 0) & (ij[:, 0] < H) & (ij[:, 1] >= 0) & (ij[:, 1] < W)]
        pad = int(np.ceil(corridor / res)) + 1
        self.i0, self.j0 = max(0, int(ij[:, 0].min()) - pad), max(0, int(ij[:, 1].min()) - pad)
        i1, j1 = min(H, int(ij[:, 0].max()) + pad + 1), min(W, int(ij[:, 1].max()) + pad + 1)
        mask = np.ones((i1 - self.i0, j1 - self.j0), dtype=bool)
        mask[ij[:, 0] - self.i0, ij[:, 1] - self.j0] = False
        near = ndimage.distance_transform_edt(mask) * res <= corridor
        self.shape = near.shape
        self.index = np.full(near.shape, -1, dtype=np.int64)
        local = np.argwhere(near)
        self.index[local[:, 0], local[:, 1]] = np.arange(len(local))
        self.local = local
        self.cells = local + np.array([self.i0, self.j0])

    def index_of(self, grid: SemanticGrid, xy) -> int:
        i, j = grid.cell_of(float(xy[0]), float(xy[1]))
        i, j = i - self.i0, j - self.j0
        if not (0 <= i < self.shape[0] and 0 <= j < self.shape[1]):
            return -1
        return int(self.index[i, j])

    def neighbour(self, di: int, dj: int) -> NDArray[np.int64]:
        H, W = self.shape
        i, j = self.local[:, 0] + di, self.local[:, 1] + dj
        ok = (i >= 0) & (i < H) & (j >= 0) & (j < W)
        out = np.full(len(self.local), -1, dtype=np.int64)
        out[ok] = self.index[i[ok], j[ok]]
        return out

    def passable_beside(self, passable: NDArray[np.bool_], di: int, dj: int) -> NDArray[np.bool_]:
        """(M,) both cells beside the diagonal step (di, dj) from each cell are passable."""
        H, W = passable.shape
        out = np.ones(len(self.cells), dtype=bool)
        for oi, oj in ((di, 0), (0, dj)):
            i, j = self.cells[:, 0] + oi, self.cells[:, 1] + oj
            ok = (i >= 0) & (i < H) & (j >= 0) & (j < W)
            out &= ok
            out[ok] &= passable[i[ok], j[ok]]
        return out

    def configuration_space(
        self, keep_out: NDArray[np.bool_], res: float, footprint: BodyFootprint, thetas: NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        """(M, K) True where the body centred on the cell at heading k covers a `keep_out` cell
        (H, W): the mask (cropped around the corridor) dilated by the cells each heading's body
        overlaps."""
        reach = (
            int(
                np.ceil(
                    np.hypot(footprint.half_length + footprint.margin, footprint.half_width + footprint.margin) / res
                )
            )
            + 1
        )
        H, W = keep_out.shape
        a0, b0 = self.i0 - reach, self.j0 - reach
        occ = np.zeros((self.shape[0] + 2 * reach, self.shape[1] + 2 * reach), dtype=bool)
        src = keep_out
        ia, ib = max(0, a0), min(H, a0 + occ.shape[0])
        ja, jb = max(0, b0), min(W, b0 + occ.shape[1])
        occ[ia - a0 : ib - a0, ja - b0 : jb - b0] = src[ia:ib, ja:jb]
        out = np.zeros((len(self.local), len(thetas)), dtype=bool)
        if not occ.any():
            return out
        # Dilation by each heading's body = (occupancy * body) > 0, the sums being small whole
        # numbers: one FFT of the window and one of the kernels give all headings at once,
        # exactly (round-off is ~1e-12 against a threshold of 0.5), where a binary dilation per
        # heading took 90 % of a plan's time.
        kernels = np.stack([body_cells(footprint, th, res, reach) for th in thetas]).astype(np.float64)
        shape = [sp_fft.next_fast_len(n + 2 * reach, real=True) for n in occ.shape]
        spectrum = sp_fft.rfft2(occ.astype(np.float64), shape) * sp_fft.rfft2(kernels, shape, axes=(-2, -1))
        full = sp_fft.irfft2(spectrum, shape, axes=(-2, -1))  # full[k, i + reach, j + reach] = dilation[i, j]
        rows, cols = self.local[:, 0] + 2 * reach, self.local[:, 1] + 2 * reach
        return (full[:, rows, cols] > 0.5).T


def _densify(points: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    if len(points) < 2:
        return points
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.vstack(out)
