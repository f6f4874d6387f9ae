"""Footprint-aware base paths: the B1's 1.0 x 0.5 m body, not the planner's disc, decides what fits.

The scene is the meeting room's layout: a lobby 1.2 m deep, a partition with a 0.75 m gap (what
the 0.85 m doorway leaves between the wall pieces' end caps), a table and a sideboard inside.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from motion.exploration import next_frontier
from motion.path_follower import PathFollower
from motion.pose_planner import BodyFootprint, PosePlanner, _Lattice, footprint_clear, soften_disc_inflation
from perception.types import SemanticGrid

RES = 0.05
TRUE_BODY = BodyFootprint(margin=0.0)


def _grid(occ: np.ndarray, x0: float = -0.5, y0: float = -0.5, inflation: float = 0.3, known=None) -> SemanticGrid:
    cost = np.where(ndimage.distance_transform_edt(~occ) * RES <= inflation, np.inf, 0.0).astype(np.float32)
    H, W = occ.shape
    return SemanticGrid(
        x0, y0, RES, occ, np.ones_like(occ) if known is None else known, np.zeros((H, W, 0), np.float32), cost
    )


def meeting_room(gap: float = 0.75, door_x: float = 3.0) -> SemanticGrid:
    x0 = y0 = -0.5
    occ = np.zeros((int(6.0 / RES), int(7.0 / RES)), bool)

    def box(xa: float, xb: float, ya: float, yb: float) -> None:
        occ[
            int(np.floor((ya - y0) / RES)) : int(np.ceil((yb - y0) / RES)),
            int(np.floor((xa - x0) / RES)) : int(np.ceil((xb - x0) / RES)),
        ] = True

    t = 0.05
    box(-t, 6 + t, -t, t), box(-t, 6 + t, 5 - t, 5 + t), box(-t, t, -t, 5 + t), box(6 - t, 6 + t, -t, 5 + t)
    box(-t, door_x - gap / 2, 1.3 - t, 1.3 + t), box(door_x + gap / 2, 6 + t, 1.3 - t, 1.3 + t)
    box(2.0, 4.0, 2.95, 3.85)  # meeting table
    box(5.475, 5.925, 2.6, 3.8)  # sideboard
    return _grid(occ)


def _person_grid(lo: int, hi: int) -> tuple[SemanticGrid, np.ndarray, np.ndarray]:
    """A 4 x 4 m grid with a person in cells lo..hi (both axes) and their 0.8 m lethal zone:
    (grid, cost, occupancy)."""
    occ = np.zeros((80, 80), bool)
    occ[lo:hi, lo:hi] = True
    cost = np.zeros(occ.shape)
    cost[ndimage.distance_transform_edt(~occ) * RES <= 0.8] = np.inf
    grid = SemanticGrid(
        0.0, 0.0, RES, occ, np.ones_like(occ), np.zeros((80, 80, 0), np.float32), cost.astype(np.float32)
    )
    return grid, cost, occ


def drive(follower: PathFollower, grid: SemanticGrid, pose, steps: int = 2000, dt: float = 0.05):
    """Integrate the follower's body-frame commands (an ideal base) until it arrives or stops."""
    pose = np.array(pose, dtype=float)
    trace, cmd = [pose.copy()], None
    for _ in range(steps):
        cmd = follower.update(grid, tuple(pose))
        if cmd.status in ("arrived", "blocked"):
            break
        c, s = np.cos(pose[2]), np.sin(pose[2])
        pose = pose + np.array([c * cmd.vx - s * cmd.vy, s * cmd.vx + c * cmd.vy, cmd.wz]) * dt
        trace.append(pose.copy())
    return cmd, np.array(trace)


def test_footprint_is_the_oriented_rectangle() -> None:
    occ = np.zeros((40, 40), bool)
    occ[20, 26] = True  # one occupied cell 0.3 m east of (1.0, 1.0) (cell centres at .025)
    grid = _grid(occ, 0.0, 0.0)
    x, y = 1.025, 1.025
    facing_it, across_it = footprint_clear(grid, np.array([[x, y, 0.0], [x, y, np.pi / 2]]), TRUE_BODY)
    assert not facing_it  # the 0.5 m half-length reaches it
    assert across_it  # the 0.25 m half-width does not


def test_disc_route_would_cut_the_jamb_but_pose_path_keeps_the_body_clear() -> None:
    grid = meeting_room()
    follower = PathFollower()
    follower.set_goal(2.72, 2.24, np.pi / 2)
    follower.update(grid, (4.7, 0.65, np.pi))
    route, poses = follower.route, follower.poses
    assert route is not None and poses is not None
    # the disc route's diagonal into the doorway, with the body along it, hits the partition
    along = [
        (a + t * (b - a), np.arctan2(*(b - a)[::-1]))
        for a, b in zip(route.points[:-1], route.points[1:])
        for t in np.linspace(0.0, 1.0, 20)
    ]
    body_on_route = np.array([[p[0], p[1], yaw] for p, yaw in along])
    assert not footprint_clear(grid, body_on_route, TRUE_BODY).all()
    # every pose of the refined path is clear with the planner's margin, and it passes the door
    assert footprint_clear(grid, poses.poses[1:], BodyFootprint()).all()
    assert poses.points[:, 1].min() < 1.0 and poses.points[-1, 1] > 2.0
    # consecutive poses are one lattice move apart: a step of at most one diagonal cell, or a turn
    steps = np.linalg.norm(np.diff(poses.points[1:], axis=0), axis=1)
    turns = np.abs(np.diff(poses.poses[1:, 2]))
    assert np.all(steps <= RES * np.sqrt(2) + 1e-9) and np.all((steps < 1e-9) | (turns < 1e-9))


@pytest.mark.parametrize(
    "start, goal",
    [
        ((4.7, 0.65, np.pi), (2.72, 2.24, np.pi / 2)),  # the failing bench trial: in from the east
        ((1.0, 0.6, 0.0), (4.85, 3.2, 0.0)),  # in from the west, round the table to the sideboard
        ((3.0, 3.0 + 1.4, np.pi), (1.0, 0.6, 0.0)),  # out of the room again
    ],
)
def test_follower_takes_the_body_through_the_narrow_entrance_without_touching(start, goal) -> None:
    grid = meeting_room()
    follower = PathFollower()
    follower.set_goal(*goal)
    cmd, trace = drive(follower, grid, start)
    assert cmd.status == "arrived"
    assert np.hypot(trace[-1, 0] - goal[0], trace[-1, 1] - goal[1]) <= 0.1
    assert footprint_clear(grid, trace, TRUE_BODY).all()


def test_follower_backs_off_a_corner_it_is_pressed_against() -> None:
    """The pose the bench trial stuck in: the body diagonal, its corner on the door jamb."""
    grid = meeting_room()
    stuck = (3.07, 1.01, 2.48)
    assert not footprint_clear(grid, np.array([stuck]), TRUE_BODY)[0]
    follower = PathFollower()
    follower.set_goal(2.72, 2.24, np.pi / 2)
    cmd, trace = drive(follower, grid, stuck)
    assert cmd.status == "arrived"
    clear = footprint_clear(grid, trace, TRUE_BODY)
    first_clear = int(np.argmax(clear))
    assert first_clear < 40 and clear[first_clear:].all()  # off the wall within 2 s, never back on it


def test_an_entrance_narrower_than_the_body_is_approached_but_not_entered() -> None:
    grid = meeting_room(gap=0.45)
    cost = np.where(np.isinf(grid.cost), 0.0, np.asarray(grid.cost, dtype=np.float64))  # pretend the disc fits
    route = np.array([[3.0, 0.65], [3.0, 2.2]])
    path = PosePlanner().plan(grid, cost, route, (3.0, 0.65, np.pi / 2), np.array([3.0, 2.2]))
    assert path is not None and not path.reaches_goal
    assert footprint_clear(grid, path.poses, BodyFootprint()).all() and path.points[-1, 1] < 1.3


def test_follower_waits_short_of_a_goal_the_body_does_not_fit_at() -> None:
    grid = meeting_room(gap=0.45)
    follower = PathFollower()
    follower.set_goal(3.0, 2.2, np.pi / 2)
    cmd, trace = drive(follower, grid, (3.0, 0.65, np.pi / 2))
    assert cmd.status == "blocked" and (cmd.vx, cmd.vy, cmd.wz) == (0.0, 0.0, 0.0)
    assert footprint_clear(grid, trace, TRUE_BODY).all()


def test_a_lethal_area_stays_lethal_for_the_pose_path() -> None:
    """Softening the disc inflation must not open a person's lethal zone, to the body either."""
    grid, cost, occ = _person_grid(39, 41)  # a person at (2, 2), 0.1 m across
    soft = soften_disc_inflation(cost, grid, 0.35)
    dist = ndimage.distance_transform_edt(~occ) * RES
    assert np.all(np.isinf(soft[(dist > 0.36) & (dist <= 0.8)])) and np.all(np.isfinite(soft[dist <= 0.35]))
    route = np.array([[0.3, 2.0], [1.2, 0.6], [2.8, 0.6], [3.7, 2.0]])  # the disc planner's way round
    path = PosePlanner().plan(grid, soft, route, (0.3, 2.0, 0.0), np.array([3.7, 2.0]))
    assert path is not None
    # the whole body, not only its centre, stays out of the zone
    assert footprint_clear(
        SemanticGrid(0.0, 0.0, RES, np.isinf(soft), grid.known, grid.features, grid.cost), path.poses[1:], TRUE_BODY
    ).all()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(0, 15))
def test_configuration_space_matches_the_footprint_test(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((50, 50)) < 0.01
    grid = _grid(occ, 0.0, 0.0)
    lattice = _Lattice(grid, np.array([[0.5, 1.25], [2.0, 1.25]]), (0.5, 1.25), (2.0, 1.25), 0.5)
    theta = 2 * np.pi * k / 16
    footprint = BodyFootprint()
    blocked = lattice.configuration_space(np.asarray(grid.occupancy), RES, footprint, np.array([theta]))[:, 0]
    centres = np.array([grid.center_of(int(i), int(j)) for i, j in lattice.cells])
    exact = ~footprint_clear(grid, np.column_stack([centres, np.full(len(centres), theta)]), footprint)
    # the cells the body overlaps hold every point of it: never less than the sampled test
    assert np.all(blocked[exact])
    # and no more than the rounding: a blocked pose has an obstacle within 1.5 cells of the body
    loose = ~footprint_clear(
        grid,
        np.column_stack([centres, np.full(len(centres), theta)]),
        BodyFootprint(margin=footprint.margin + 1.5 * RES),
    )
    assert np.all(loose[blocked])


def test_frontier_goals_leave_room_for_the_body() -> None:
    grid = meeting_room()
    known = np.zeros(grid.shape, bool)
    known[:, :] = False
    known[: int((1.3 + 0.5) / RES), :] = True  # only the lobby and the partition are mapped
    seen = SemanticGrid(grid.origin_x, grid.origin_y, RES, grid.occupancy & known, known, grid.features, grid.cost)
    goal = next_frontier(seen, np.array([1.0, 0.6]))
    assert goal is not None
    thetas = np.linspace(0.0, np.pi, 8, endpoint=False)
    assert footprint_clear(seen, np.column_stack([np.full(8, goal.x), np.full(8, goal.y), thetas])).any()


def test_a_robot_a_person_walked_up_to_gets_out_of_the_zone_without_touching() -> None:
    grid, _, _ = _person_grid(38, 42)  # a person at (2, 2), 0.2 m across
    start = (1.3, 2.0, 0.0)  # 0.7 m from the person, facing them: inside the zone
    follower = PathFollower()
    follower.set_goal(0.5, 3.5, np.pi)
    follower.update(grid, start)
    assert follower.poses is not None  # the pose path leaves the zone rather than giving up
    cmd, trace = drive(follower, grid, start)
    assert cmd.status == "arrived"
    assert footprint_clear(grid, trace, TRUE_BODY).all()  # never touches the person


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(20, 90),
    density=st.sampled_from([0.0, 0.003, 0.03, 0.15]),
    seed=st.integers(0, 10_000),
    margin=st.sampled_from([0.0, 0.04, 0.1]),
)
def test_the_configuration_space_is_the_body_dilation_of_the_obstacles(n, density, seed, margin) -> None:
    """The FFT c-space equals a binary dilation by each heading's body cells, cell for cell."""
    from motion.pose_planner import body_cells

    rng = np.random.default_rng(seed)
    res, footprint = 0.05, BodyFootprint(margin=margin)
    occ = rng.random((n, n)) < density
    grid = SemanticGrid(
        0.0, 0.0, res, occ, np.ones((n, n), bool), np.zeros((n, n, 1), np.float32), np.zeros((n, n), np.float32)
    )
    route = rng.uniform(0.1, n * res - 0.1, (3, 2))
    lattice = _Lattice(grid, route, route[0], route[-1], 0.8)
    thetas = np.arange(16) * 2 * np.pi / 16
    got = lattice.configuration_space(occ, res, footprint, thetas)
    reach = int(np.ceil(np.hypot(footprint.half_length + margin, footprint.half_width + margin) / res)) + 1
    padded = np.pad(occ, reach)
    for k, theta in enumerate(thetas):
        hit = ndimage.binary_dilation(padded, structure=body_cells(footprint, theta, res, reach))
        expected = hit[lattice.cells[:, 0] + reach, lattice.cells[:, 1] + reach]
        assert np.array_equal(got[:, k], expected)


def _perceived_lobby(grid: SemanticGrid) -> SemanticGrid:
    """The lobby as the head camera maps it: its walls a cell thicker, 1.1 m free between them
    (the bare body turning across it needs 1.12 m)."""
    occ = np.array(grid.occupancy, copy=True)
    lobby = slice(*[grid.cell_of(1.0, y)[0] for y in (0.0, 1.3)])
    rows = np.flatnonzero(occ[lobby, grid.cell_of(1.0, 0.0)[1]]) + lobby.start
    for r in rows:
        occ[r + 1 if r < grid.cell_of(0, 0.65)[0] else r - 1, :] |= occ[r, :]
    cost = np.where(ndimage.distance_transform_edt(~occ) * RES <= 0.35, np.inf, 0.0).astype(np.float32)
    return SemanticGrid(grid.origin_x, grid.origin_y, RES, occ, grid.known, grid.features, cost)


def test_a_goal_heading_the_body_cannot_take_there_is_not_turned_to() -> None:
    """A frontier's view heading across the 1.2 m lobby: turned to, the body would jam between
    its two walls (and no path could start from there); the follower stops as the path ends."""
    grid = _perceived_lobby(meeting_room())
    follower = PathFollower()
    follower.set_goal(4.7, 0.65, -2.03)
    cmd, trace = drive(follower, grid, (3.6, 0.65, 0.0))
    assert cmd.status == "arrived"
    assert np.hypot(trace[-1, 0] - 4.7, trace[-1, 1] - 0.65) <= 0.1
    assert footprint_clear(grid, trace, TRUE_BODY).all()
    assert abs(trace[-1, 2]) < 0.3  # still along the lobby


def test_a_goal_heading_the_body_can_take_there_is_still_reached() -> None:
    grid = meeting_room()
    follower = PathFollower()
    follower.set_goal(4.7, 0.65, np.pi)  # turned round within the lobby's length: it fits
    cmd, trace = drive(follower, grid, (3.6, 0.65, 0.0))
    assert cmd.status == "arrived" and abs(abs(trace[-1, 2]) - np.pi) < 0.1
    assert footprint_clear(grid, trace, TRUE_BODY).all()
