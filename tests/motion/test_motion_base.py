"""Base navigation: grid search optimality, affordances, smoothing, follower, goals, frontiers."""

from __future__ import annotations

import heapq

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motion.base_goal import footprint_free, select_standoff
from motion.exploration import coverage, frontier_cells, next_frontier
from motion.grid_planner import GridCosts, GridPlanner, GridPlanningError, segment_cost, traversal_cost
from motion.path_follower import B1_FORWARD, B1_SIDE, B1_YAW, FollowerConfig, PathFollower, pursuit_command
from motion.z1_kinematics import Z1Kinematics
from perception.types import SemanticGrid

NO_INFLATION = GridCosts(robot_radius=0.0, inflation_radius=0.0, unknown_cost=0.0, unknown_margin=0.0)
"""A closed world: no inflation, no unobserved ground around the map."""


def make_grid(cost, occupancy=None, known=None, resolution=0.1, stamp=0.0) -> SemanticGrid:
    cost = np.asarray(cost, dtype=np.float32)
    H, W = cost.shape
    return SemanticGrid(
        origin_x=0.0,
        origin_y=0.0,
        resolution=resolution,
        occupancy=np.zeros((H, W), bool) if occupancy is None else occupancy,
        known=np.ones((H, W), bool) if known is None else known,
        features=np.zeros((H, W, 1), np.float32),
        cost=cost,
        stamp=stamp,
    )


def reference_distances(cost: np.ndarray, res: float, start) -> np.ndarray:
    """Textbook heapq Dijkstra with the planner's edge rule (length x (1 + mean cell cost),
    no corner cutting): the cost (H, W) from `start` to every cell, inf where unreachable."""
    H, W = cost.shape
    dist = np.full((H, W), np.inf)
    dist[start] = 0.0
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, (i, j) = heapq.heappop(heap)
        if (i, j) in done:
            continue
        done.add((i, j))
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                n = (i + di, j + dj)
                if (di, dj) == (0, 0) or not (0 <= n[0] < H and 0 <= n[1] < W):
                    continue
                w = np.hypot(di, dj) * res * (1 + 0.5 * (cost[i, j] + cost[n]))
                if di and dj and not (np.isfinite(cost[i + di, j]) and np.isfinite(cost[i, j + dj])):
                    continue  # no squeezing diagonally between two lethal cells
                if np.isfinite(w) and d + w < dist[n]:
                    dist[n] = d + w
                    heapq.heappush(heap, (d + w, n))
    return dist


def brute_force_dijkstra(cost: np.ndarray, res: float, start, goal) -> float:
    return float(reference_distances(cost, res, start)[goal])


def assert_valid_path(cost: np.ndarray, res: float, cells: np.ndarray, start, goal, total: float) -> None:
    """A grid path: from start to goal in 8-connected steps, never on a lethal cell, no diagonal
    step beside one, and `total` its cost by the edge rule."""
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    assert all(np.isfinite(cost[i, j]) for i, j in cells)
    steps = np.diff(cells, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)  # contiguous, 8-connected, no standing still
    price = 0.0
    for (i, j), (di, dj) in zip(cells[:-1], steps):
        if di and dj:
            assert np.isfinite(cost[i + di, j]) and np.isfinite(cost[i, j + dj])  # no corner cut
        price += np.hypot(di, dj) * res * (1 + 0.5 * (cost[i, j] + cost[i + di, j + dj]))
    assert total == pytest.approx(price, rel=1e-12)


def center(grid: SemanticGrid, cell) -> np.ndarray:
    return np.array(grid.center_of(*cell))


small_grids = st.integers(4, 12).flatmap(
    lambda n: st.lists(st.one_of(st.floats(0.0, 5.0), st.just(float("inf"))), min_size=n * n, max_size=n * n).map(
        lambda v: np.array(v, dtype=np.float64).reshape(n, n)
    )
)


@settings(max_examples=60, deadline=None)
@given(cost=small_grids)
def test_search_is_optimal_against_brute_force(cost: np.ndarray) -> None:
    n = cost.shape[0]
    cost[0, 0] = cost[n - 1, n - 1] = 0.0
    grid = make_grid(cost)
    planner = GridPlanner(NO_INFLATION, smoothing=False)
    path = planner.plan(grid, center(grid, (0, 0)), center(grid, (n - 1, n - 1)))
    cost = grid.cost.astype(np.float64)  # the grid stores float32
    expected = brute_force_dijkstra(cost, 0.1, (0, 0), (n - 1, n - 1))
    if not np.isfinite(expected):
        assert path is None
    else:
        assert path is not None and path.cost == pytest.approx(expected, rel=1e-9)
        assert all(np.isfinite(cost[i, j]) for i, j in path.cells)


def _reference_search(cost: np.ndarray, res: float, start: tuple[int, int]):  # type: ignore[no-untyped-def]
    """The search as first written: a COO edge list per offset, `tocsr()`, scipy's Dijkstra."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    H, W = cost.shape
    idx = np.arange(H * W).reshape(H, W)
    rows, cols, weights = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r1, c0, c1 = H - di, max(0, -dj), W - max(0, dj)
        ca, cb = cost[0:r1, c0:c1], cost[di : r1 + di, c0 + dj : c1 + dj]
        w = np.hypot(di, dj) * res * (1.0 + 0.5 * (ca + cb))
        if di and dj:
            w = np.where(np.isfinite(cost[di : r1 + di, c0:c1] + cost[0:r1, c0 + dj : c1 + dj]), w, np.inf)
        ok = np.isfinite(w)
        rows.append(idx[0:r1, c0:c1][ok])
        cols.append(idx[di : r1 + di, c0 + dj : c1 + dj][ok])
        weights.append(w[ok])
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(H * W, H * W))
    return dijkstra(graph.tocsr(), directed=False, indices=start[0] * W + start[1], return_predecessors=True)


@settings(max_examples=40, deadline=None)
@given(cost=small_grids, wide=st.integers(1, 3))
def test_the_search_is_the_reference_search_ties_included(cost: np.ndarray, wide: int) -> None:
    """Same distances and the same predecessor on every cell (equal-cost ties broken alike), in
    the full search and in a plan's search bounded by its goal, so paths, and every mission's
    log, stay what they were."""
    from motion.grid_planner import GridSearch

    cost = np.tile(cost, (1, wide))[:, : cost.shape[1] + wide]  # non-square grids too
    cost[0, 0] = 0.0
    search = GridSearch(cost, 0.1, (0, 0))
    dist, pred = _reference_search(cost, 0.1, (0, 0))
    assert np.array_equal(search.distance.ravel(), dist)
    H, W = cost.shape
    for cell in np.ndindex(H, W):
        cells = search.cells_to(cell)
        if cells is None:
            assert not np.isfinite(dist[cell[0] * W + cell[1]])
            continue
        for (i, j), (pi, pj) in zip(cells[1:], cells[:-1]):
            assert pred[i * W + j] == pi * W + pj
        toward = GridSearch(cost, 0.1, (0, 0), goal=cell).cells_to(cell)  # a plan's bounded search
        assert toward is not None and np.array_equal(toward, cells)


@st.composite
def grids_with_ends(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """A random H x W cost map (0-5, a share of lethal cells) and two passable cells."""
    H, W = draw(st.integers(2, 14)), draw(st.integers(2, 14))
    lethal = draw(st.floats(0.0, 0.45))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    cost = rng.uniform(0.0, 5.0, (H, W))
    cost[rng.uniform(size=(H, W)) < lethal] = np.inf
    start = (draw(st.integers(0, H - 1)), draw(st.integers(0, W - 1)))
    goal = (draw(st.integers(0, H - 1)), draw(st.integers(0, W - 1)))
    cost[start] = draw(st.floats(0.0, 5.0))
    cost[goal] = draw(st.floats(0.0, 5.0))
    return cost, start, goal


@settings(max_examples=150, deadline=None)
@given(case=grids_with_ends())
def test_plans_are_optimal_and_valid_on_random_grids(case) -> None:  # type: ignore[no-untyped-def]
    """Against a textbook Dijkstra: the same optimal cost (paths may differ on ties), or no plan
    exactly when the goal is unreachable; the path is a valid grid path of that cost."""
    cost, start, goal = case
    grid = make_grid(cost)
    cost = grid.cost.astype(np.float64)  # the grid stores float32
    expected = reference_distances(cost, 0.1, start)
    path = GridPlanner(NO_INFLATION, smoothing=False).plan(grid, center(grid, start), center(grid, goal))
    if not np.isfinite(expected[goal]):
        assert path is None
        return
    assert path is not None and path.cost == pytest.approx(expected[goal], rel=1e-9)
    assert_valid_path(cost, 0.1, path.cells, start, goal, path.cost)


@settings(max_examples=60, deadline=None)
@given(case=grids_with_ends())
def test_the_search_from_the_robot_prices_every_cell_optimally(case) -> None:  # type: ignore[no-untyped-def]
    """`search_from` (goal selection, frontiers): the cheapest cost to every cell, and a valid path
    of that cost to each reachable one."""
    cost, start, _ = case
    grid = make_grid(cost)
    cost = grid.cost.astype(np.float64)
    search = GridPlanner(NO_INFLATION).search_from(grid, center(grid, start), cost)
    assert search is not None
    expected = reference_distances(cost, 0.1, start)
    assert np.array_equal(np.isfinite(search.distance), np.isfinite(expected))
    reached = np.isfinite(expected)
    np.testing.assert_allclose(search.distance[reached], expected[reached], rtol=1e-9)
    for cell in map(tuple, np.argwhere(reached)):
        cells = search.cells_to(cell)
        assert cells is not None
        assert_valid_path(cost, 0.1, cells, start, cell, float(search.distance[cell]))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_replans_on_a_changed_map_search_the_changed_map(seed: int) -> None:
    """Replans reuse the last graph and rewrite only what changed: after each change (a few
    cells, a block at the edge, most of the map, another shape or resolution) the search is the
    one built from scratch."""
    from motion import grid_planner
    from motion.grid_planner import GridSearch

    rng = np.random.default_rng(seed)
    cost = rng.uniform(0.0, 3.0, (17, 23))
    res, start = 0.1, (0, 0)
    cost[start] = 0.0
    GridSearch(cost, res, start)  # the map before the changes
    for step in range(12):
        kind = rng.integers(0, 6)
        H, W = cost.shape
        if kind == 0:  # a few cells anywhere: lethal, cheaper, dearer
            for _ in range(rng.integers(1, 4)):
                cost[rng.integers(0, H), rng.integers(0, W)] = rng.choice([np.inf, 0.0, rng.uniform(0, 5)])
        elif kind == 1:  # a person at the map's edge or corner
            i, j = rng.choice([0, H - 3]), rng.integers(0, W - 3)
            cost[i : i + 3, j : j + 3] = np.inf
        elif kind == 2:  # most of the map
            cost = np.where(rng.uniform(size=cost.shape) < 0.6, rng.uniform(0, 3, cost.shape), cost)
        elif kind == 3:  # another shape
            cost = rng.uniform(0.0, 3.0, (rng.integers(5, 20), rng.integers(5, 20)))
        elif kind == 4:  # another resolution
            res = float(rng.choice([0.05, 0.1]))
        # kind 5: unchanged
        cost[start] = 0.0
        search = GridSearch(cost, res, start)
        dist, pred = _reference_search(cost, res, start)
        assert np.array_equal(search.distance.ravel(), dist), (step, kind)
        if kind == 5:
            assert grid_planner._GRAPHS.rewritten == 0  # the same map: the same graph
        if kind == 0:
            assert grid_planner._GRAPHS.rewritten <= 3 * 9 + 1  # around the changed cells only


def test_a_plan_searches_only_as_far_as_its_goal() -> None:
    """A near goal on a big map settles a fraction of the cells a full search does, with the same
    costs there; a goal walled off ends the search once the robot's side is exhausted."""
    from motion.grid_planner import GridSearch

    rng = np.random.default_rng(3)
    cost = rng.uniform(0.0, 1.0, (120, 120))
    full = GridSearch(cost, 0.1, (60, 60))
    near = GridSearch(cost, 0.1, (60, 60), goal=(66, 63))
    settled = np.isfinite(near.distance)
    assert settled.sum() < 0.25 * np.isfinite(full.distance).sum()
    assert np.array_equal(near.distance[settled], full.distance[settled])
    assert np.array_equal(near.cells_to((66, 63)), full.cells_to((66, 63)))
    cost[:, 90] = np.inf  # a lethal wall: the far side cannot be reached
    walled = GridSearch(cost, 0.1, (60, 60), goal=(60, 100))
    assert walled.cells_to((60, 100)) is None
    assert np.all(np.isfinite(walled.distance[:, :90]))  # the near side was searched out


@settings(max_examples=40, deadline=None)
@given(cost=small_grids)
def test_smoothed_paths_never_touch_lethal_cells(cost: np.ndarray) -> None:
    n = cost.shape[0]
    cost[0, 0] = cost[n - 1, n - 1] = 0.0
    grid = make_grid(cost)
    path = GridPlanner(NO_INFLATION).plan(grid, center(grid, (0, 0)), center(grid, (n - 1, n - 1)))
    if path is None:
        return
    for a, b in zip(path.cells[:-1], path.cells[1:]):
        assert np.isfinite(segment_cost(cost, 0.1, a.astype(float), b.astype(float)))


def test_lawn_is_avoided_when_a_detour_exists() -> None:
    cost = np.zeros((40, 40))
    cost[15:25, 0:30] = 5.0  # a lawn band with a gap on the right
    grid = make_grid(cost)
    path = GridPlanner(NO_INFLATION).plan(grid, np.array([0.5, 0.5]), np.array([0.5, 3.5]))
    assert path is not None
    dense = _densify(path.points)
    cells = np.array([grid.cell_of(x, y) for x, y in dense])
    assert np.all(cost[cells[:, 0], cells[:, 1]] == 0.0)  # never on the lawn
    assert path.length > 5.0  # it went round through the gap (straight would be 3 m)


def test_lawn_is_crossed_when_the_detour_is_too_long_but_a_person_never() -> None:
    cost = np.zeros((40, 40))
    cost[15:25, :] = 0.5
    grid = make_grid(cost)
    path = GridPlanner(NO_INFLATION).plan(grid, np.array([0.5, 0.5]), np.array([0.5, 3.5]))
    assert path is not None  # no way round: a cheap lawn is crossed
    cost[15:25, :] = np.inf  # a person-wide lethal wall
    assert GridPlanner(NO_INFLATION).plan(make_grid(cost), np.array([0.5, 0.5]), np.array([0.5, 3.5])) is None


def test_occupancy_inflation_keeps_the_footprint_clear() -> None:
    occ = np.zeros((60, 60), bool)
    occ[20:40, 28:32] = True  # a wall in the middle
    grid = make_grid(np.zeros((60, 60)), occupancy=occ)
    costs = GridCosts(robot_radius=0.35, inflation_radius=0.6, unknown_margin=0.0)
    path = GridPlanner(costs).plan(grid, np.array([1.0, 3.0]), np.array([5.0, 3.0]))
    assert path is not None
    occ_pts = np.argwhere(occ)[:, ::-1] * 0.1 + 0.05
    for p in _densify(path.points):
        assert np.min(np.linalg.norm(occ_pts - p, axis=1)) > 0.35


def test_bad_inputs_raise() -> None:
    grid = make_grid(np.zeros((10, 10)))
    with pytest.raises(GridPlanningError, match="finite"):
        GridPlanner().plan(grid, np.array([np.nan, 0.5]), np.array([0.5, 0.5]))
    with pytest.raises(GridPlanningError, match="NaN or negative"):
        traversal_cost(make_grid(np.full((4, 4), -1.0)))


def _densify(points: np.ndarray, step: float = 0.02) -> np.ndarray:
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


finite = st.floats(-20, 20, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    path=st.lists(st.tuples(finite, finite), min_size=1, max_size=6).map(np.array),
    pose=st.tuples(finite, finite, st.floats(-10, 10)),
    goal_yaw=st.one_of(st.none(), st.floats(-4, 4)),
    cruise=st.floats(0.05, 1.2),
)
def test_follower_commands_stay_within_b1_ranges(path, pose, goal_yaw, cruise) -> None:
    cmd = pursuit_command(path.astype(float), pose, FollowerConfig(cruise_speed=cruise), goal_yaw)
    assert B1_FORWARD[0] <= cmd.vx <= B1_FORWARD[1]
    assert B1_SIDE[0] <= cmd.vy <= B1_SIDE[1]
    assert B1_YAW[0] <= cmd.wz <= B1_YAW[1]


def _drive(follower: PathFollower, grid_at, pose, steps=800, dt=0.05):
    pose = np.array(pose, dtype=float)
    trace = [pose.copy()]
    cmd = None
    for k in range(steps):
        cmd = follower.update(grid_at(k), tuple(pose))
        if cmd.status in ("arrived", "blocked"):
            break
        c, s = np.cos(pose[2]), np.sin(pose[2])
        pose += np.array([c * cmd.vx - s * cmd.vy, s * cmd.vx + c * cmd.vy, cmd.wz]) * dt
        trace.append(pose.copy())
    return cmd, np.array(trace)


def test_follower_reaches_the_goal_and_heading() -> None:
    grid = make_grid(np.zeros((60, 60)))
    follower = PathFollower(GridPlanner(NO_INFLATION))
    follower.set_goal(5.0, 4.0, np.pi / 2)
    cmd, trace = _drive(follower, lambda k: grid, (0.5, 0.5, 0.0))
    assert cmd.status == "arrived"
    assert np.hypot(trace[-1, 0] - 5.0, trace[-1, 1] - 4.0) <= 0.12
    assert abs((trace[-1, 2] - np.pi / 2 + np.pi) % (2 * np.pi) - np.pi) <= 0.08


def test_follower_replans_around_a_person_who_walks_in() -> None:
    free = make_grid(np.zeros((60, 60)), stamp=1.0)
    blocked_cost = np.zeros((60, 60))
    blocked_cost[25:35, 0:45] = np.inf  # a person (lethal, inflated) across the straight line
    blocked = make_grid(blocked_cost, stamp=2.0)
    follower = PathFollower(GridPlanner(NO_INFLATION))
    follower.set_goal(1.0, 5.0)
    cmd, trace = _drive(follower, lambda k: free if k < 5 else blocked, (1.0, 1.0, np.pi / 2))
    assert cmd.status == "arrived" and follower.replans == 2
    for x, y, _ in trace:
        i, j = blocked.cell_of(x, y)
        assert np.isfinite(blocked_cost[i, j])


def test_follower_stops_when_no_path() -> None:
    cost = np.zeros((40, 40))
    cost[20, :] = np.inf
    follower = PathFollower(GridPlanner(NO_INFLATION))
    follower.set_goal(1.0, 3.5)
    cmd = follower.update(make_grid(cost), (1.0, 0.5, 0.0))
    assert cmd.status == "blocked" and (cmd.vx, cmd.vy, cmd.wz) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        follower.update(make_grid(cost), (np.nan, 0.5, 0.0))


def test_standoff_faces_the_receptacle_on_a_free_cell_and_the_arm_reaches() -> None:
    occ = np.zeros((80, 80), bool)
    occ[38:43, 38:43] = True  # a 0.5 m table at (4.05, 4.05)
    cost = np.zeros((80, 80))
    cost[:, :38] = 4.0  # a lawn on the left: the robot should come from the right
    grid = make_grid(cost, occupancy=occ)
    kin = Z1Kinematics()
    target = np.array([4.05, 4.05, 0.85])
    goal = select_standoff(grid, np.array([7.0, 4.0]), target, kin, GridPlanner(GridCosts(0.3, 0.5)))
    assert goal is not None and goal.ik.success
    assert goal.x > 4.05  # on the lawn-free side
    assert abs(np.arctan2(target[1] - goal.y, target[0] - goal.x) - goal.yaw) < 1e-9
    i, j = grid.cell_of(goal.x, goal.y)
    assert np.isfinite(traversal_cost(grid, GridCosts(0.3, 0.5))[i, j])
    assert footprint_free(grid, goal.x, goal.y, goal.yaw)  # the 1 m body fits, facing the table
    assert np.hypot(goal.x - 4.05, goal.y - 4.05) >= 0.25 + 0.5
    T = goal.T_map_base() @ kin.T_base_arm @ kin.fk(goal.ik.q)
    np.testing.assert_allclose(T[:3, 3], target, atol=1e-3)


def test_frontier_exploration_picks_a_reachable_frontier_until_covered() -> None:
    known = np.zeros((50, 50), bool)
    known[:, :20] = True  # the left part is mapped
    grid = make_grid(np.zeros((50, 50)), known=known)
    front = frontier_cells(grid)
    assert front[:, 19].all() and not front[:, :19].any()
    goal = next_frontier(grid, np.array([0.5, 2.5]), GridPlanner(NO_INFLATION))
    assert goal is not None and 1.8 <= goal.x <= 2.0
    assert abs(goal.yaw) < 0.3  # facing the unknown side (+x)
    assert coverage(grid) == pytest.approx(0.4)
    done = make_grid(np.zeros((50, 50)))
    assert next_frontier(done, np.array([0.5, 2.5])) is None and coverage(done) == 1.0


def test_frontier_exploration_finishes_the_room_before_the_open_floor_beyond_it() -> None:
    # 6 x 6 m at 5 cm: a 0.5 m unseen pocket 1.5 m from the robot (where it began), and unseen
    # open floor along the far edge, 4.5 m off: the larger frontier by far
    known = np.ones((120, 120), bool)
    known[50:60, 50:60] = False  # the pocket, about (2.75, 2.75)
    known[:, 119] = False  # the open floor, x = 5.95
    grid = make_grid(np.zeros((120, 120)), known=known, resolution=0.05)
    here = np.array([1.5, 3.0])
    goal = next_frontier(grid, here, GridPlanner(NO_INFLATION), home=here)
    assert goal is not None and goal.x < 3.5  # the pocket
    greedy = next_frontier(grid, here, GridPlanner(NO_INFLATION), size_cap=10**9)
    assert greedy is not None and greedy.x > 5.5  # size per cost alone: out onto the open floor


def test_robot_off_the_mapped_area_still_gets_a_path() -> None:
    grid = make_grid(np.zeros((30, 30)))  # maps x, y in [0, 3) m
    path = GridPlanner(NO_INFLATION).plan(grid, np.array([4.0, -1.0]), np.array([1.0, 1.0]))
    assert path is not None
    np.testing.assert_allclose(path.points[0], [4.05, -0.95], atol=0.051)
    follower = PathFollower(GridPlanner(NO_INFLATION))
    follower.set_goal(1.0, 1.0)
    cmd, trace = _drive(follower, lambda k: grid, (4.0, -1.0, 0.0))
    assert cmd.status == "arrived"
    frontier = next_frontier(grid, np.array([4.0, -1.0]), GridPlanner(NO_INFLATION))
    assert frontier is not None and 0 <= frontier.x < 3 and 0 <= frontier.y < 3  # the map's edge
    off_map_goal = GridPlanner(NO_INFLATION).plan(grid, np.array([1.0, 1.0]), np.array([5.0, 0.5]))
    assert off_map_goal is not None  # through unobserved cells, at their cost
    with pytest.raises(GridPlanningError, match="finite"):
        GridPlanner().plan(grid, np.array([np.inf, 0.0]), np.array([1.0, 1.0]))


def test_b1_footprint_is_a_rectangle() -> None:
    occ = np.zeros((40, 40), bool)
    occ[:, 25] = True  # a wall at x = 2.5 m
    grid = make_grid(np.zeros((40, 40)), occupancy=occ)
    assert footprint_free(grid, 2.1, 2.0, np.pi / 2)  # side-on: 0.25 m half width fits
    assert not footprint_free(grid, 2.1, 2.0, 0.0)  # nose-on: 0.5 m half length does not
    assert not footprint_free(grid, 0.2, 2.0, 0.0)  # hanging off the map


def test_a_way_round_may_lead_through_unobserved_ground() -> None:
    cost = np.zeros((40, 40))
    cost[15:25, :] = np.inf  # a lethal strip across the whole mapped area
    grid = make_grid(cost)
    closed = GridPlanner(NO_INFLATION).plan(grid, np.array([0.5, 0.5]), np.array([0.5, 3.5]))
    assert closed is None
    optimistic = GridPlanner(GridCosts(0.0, 0.0, unknown_cost=1.0, unknown_margin=2.0))
    path = optimistic.plan(grid, np.array([0.5, 0.5]), np.array([0.5, 3.5]))
    assert path is not None
    assert path.points[:, 0].min() < 0.0 or path.points[:, 0].max() > 4.0  # round the end, off the map
    for p in _densify(path.points):
        i, j = grid.cell_of(*p)
        assert not (0 <= i < 40 and 0 <= j < 40) or np.isfinite(cost[i, j])


def test_standoff_serves_another_surface_point_when_the_preferred_one_is_boxed_in() -> None:
    occ = np.zeros((80, 80), bool)
    occ[30:50, 20:34] = True  # a deep counter, x = 2.0 .. 3.4, y = 3.0 .. 5.0
    cost = np.zeros((80, 80))
    cost[:, :20] = np.inf  # the whole west side is lethal (a "keep off" area)
    cost[:30, 20:34] = np.inf  # and the counter's south end
    grid = make_grid(cost, occupancy=occ)
    kin = Z1Kinematics()
    preferred = np.array([2.05, 3.5, 0.85])  # near the west edge: only reachable from the west
    others = np.array([[3.35, y, 0.85] for y in np.arange(3.1, 4.9, 0.2)])  # along the east edge
    planner = GridPlanner(GridCosts(0.3, 0.5, unknown_margin=0.0))
    assert select_standoff(grid, np.array([6.0, 4.0]), preferred, kin, planner) is None
    goal = select_standoff(grid, np.array([6.0, 4.0]), np.vstack([preferred, others]), kin, planner)
    assert goal is not None and goal.target is not None and goal.target[0] == pytest.approx(3.35)
    assert goal.x > 3.4 and footprint_free(grid, goal.x, goal.y, goal.yaw)
    T = goal.T_map_base() @ kin.T_base_arm @ kin.fk(goal.ik.q)
    np.testing.assert_allclose(T[:3, 3], goal.target, atol=1e-3)
