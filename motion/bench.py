"""`geff bench planning`: timings of the planners, as one JSON-able dict.

- astar_ms_200x200 / astar_ms_400x400: median ms of `GridPlanner.plan` (cost map with
  inflation + search + smoothing) corner to corner on 0.05 m grids with random walls, boxes and
  lawn patches (no unknown margin, so the searched grid is exactly that size).
- astar_replan_ms_400x400: median ms of the replan after the robot moved 10 cells on along that
  path and a person (lethal 0.5 m square) stepped onto its middle: what the follower does on a
  new grid, where the search reuses the graph of the last plan and rewrites the changed cells'.
- ompl_median_ms / ompl_success_rate: `--ompl-plans` (100) RRTConnect plans (2 s budget) from a random collision-free
  configuration with the TCP low over the table's left side to one over its right side, past
  clutter, two tall bottles in the middle and under a shelf board.
- ruckig_us: median us of one 6-joint rest-to-rest ruckig calculation.
- ik_us / ik_success_rate: 6-DOF IK (default seeds) for the FK of random collision-free
  configurations (reachable by construction).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from perception.types import SemanticGrid


def _grid(n: int, rng: np.random.Generator, resolution: float = 0.05) -> SemanticGrid:
    occ = np.zeros((n, n), bool)
    cost = np.zeros((n, n), np.float32)
    for _ in range(n // 10):
        i, j = rng.integers(0, n, 2)
        h, w = rng.integers(2, max(3, n // 8), 2)
        occ[i : i + h, j : j + w] = True
    for _ in range(n // 40):
        i, j = rng.integers(0, n, 2)
        cost[i : i + n // 6, j : j + n // 6] = 3.0  # lawn
    occ[:12, :12] = False
    occ[-12:, -12:] = False
    return SemanticGrid(0.0, 0.0, resolution, occ, np.ones((n, n), bool), np.zeros((n, n, 1), np.float32), cost)


def bench_grid(n: int, repeats: int, rng: np.random.Generator) -> tuple[float, float]:
    from motion.grid_planner import GridCosts, GridPlanner

    # No unknown margin: the grid searched is exactly n x n (the default pads 3 m per side).
    planner = GridPlanner(GridCosts(robot_radius=0.15, inflation_radius=0.4, unknown_margin=0.0))
    times, found = [], 0
    for _ in range(repeats):
        grid = _grid(n, rng)
        start = np.array(grid.center_of(3, 3))
        goal = np.array(grid.center_of(n - 4, n - 4))
        t0 = time.perf_counter()
        path = planner.plan(grid, start, goal)
        times.append(time.perf_counter() - t0)
        found += path is not None
    return float(np.median(times) * 1e3), found / repeats


def bench_replan(n: int, repeats: int, rng: np.random.Generator) -> float:
    """Median ms of a replan as the follower makes it: the robot 10 cells on along its path, a
    person (lethal, 0.5 m square) stepped onto the path's middle; cost map, search, smoothing."""
    from motion.grid_planner import GridCosts, GridPlanner

    planner = GridPlanner(GridCosts(robot_radius=0.15, inflation_radius=0.4, unknown_margin=0.0))
    times = []
    for _ in range(repeats):
        grid = _grid(n, rng)
        goal = np.array(grid.center_of(n - 4, n - 4))
        first = planner.plan(grid, np.array(grid.center_of(3, 3)), goal)
        if first is None:
            continue
        cells = planner.search_from(grid, first.points[0], goal=(n - 4, n - 4)).cells_to((n - 4, n - 4))
        i, j = cells[len(cells) // 2]
        cost = np.array(grid.cost)
        cost[max(0, i - 5) : i + 5, max(0, j - 5) : j + 5] = np.inf
        moved = SemanticGrid(0.0, 0.0, grid.resolution, grid.occupancy, grid.known, grid.features, cost, stamp=1.0)
        t0 = time.perf_counter()
        planner.plan(moved, np.array(grid.center_of(*cells[10])), goal)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3) if times else float("nan")


def table_scene(rng: np.random.Generator):
    """A cluttered table in front of the arm (arm frame = map): top at the mount height, objects,
    a shelf."""
    from motion.collision import Box, CollisionScene

    def box(c, s):
        T = np.eye(4)
        T[:3, 3] = c
        return Box(np.asarray(s, float), T)

    boxes = [box([0.6, 0.0, -0.03], [0.5, 1.2, 0.06])]  # table top, just ahead of the B1 body
    for _ in range(6):  # small clutter anywhere on the table
        c = rng.uniform([0.35, -0.5, 0.0], [0.75, 0.5, 0.0])
        sz = rng.uniform([0.04, 0.04, 0.06], [0.08, 0.08, 0.15])
        c[2] = sz[2] / 2
        boxes.append(box(c, sz))
    for y in (-0.05, 0.08):  # tall bottles in the middle, between the two work areas
        sz = np.array([0.07, 0.07, rng.uniform(0.25, 0.35)])
        boxes.append(box([rng.uniform(0.4, 0.6), y, sz[2] / 2], sz))
    boxes.append(box([0.6, 0.0, 0.5], [0.35, 1.2, 0.02]))  # shelf board above the table
    return CollisionScene(boxes=boxes)


def bench_ompl(n_plans: int, rng: np.random.Generator, budget: float) -> tuple[float, float, int]:
    from motion.arm_planner import ArmPlanner
    from motion.ik import IKOptions, solve_position

    planner = ArmPlanner()
    planner.set_scene(table_scene(rng))
    kin = planner.kinematics
    configs = []
    tries = 0
    while len(configs) < 2 * n_plans and tries < 100 * n_plans:
        tries += 1
        side = 1.0 if len(configs) % 2 == 0 else -1.0  # alternate: left work area, right one
        p = rng.uniform([0.3, 0.15, 0.05], [0.7, 0.45, 0.25]) * [1.0, side, 1.0]
        down = np.array([0.0, 0.0, -1.0]) if rng.uniform() < 0.5 else None
        ik = solve_position(kin, p, down, options=IKOptions(max_seeds=4), rng=rng, is_valid=planner.is_valid)
        if ik.success and ik.q is not None:
            configs.append(ik.q)
    times, ok, searched = [], 0, 0
    for k in range(0, len(configs) - 1, 2):
        plan = planner.plan(configs[k], configs[k + 1], time_budget=budget)
        times.append(plan.planning_time)
        ok += plan.solved
        searched += plan.detail != "straight segment is free"
    n = max(1, len(times))
    return float(np.median(times) * 1e3) if times else float("nan"), ok / n, searched


def bench_ruckig(repeats: int, rng: np.random.Generator) -> float:
    from drivers import z1_model
    from motion.trajectory import TrajectoryLimits, segment_trajectory

    limits = TrajectoryLimits()
    times = []
    for _ in range(repeats):
        a = rng.uniform(z1_model.ARM_LOWER, z1_model.ARM_UPPER)
        b = rng.uniform(z1_model.ARM_LOWER, z1_model.ARM_UPPER)
        t0 = time.perf_counter()
        segment_trajectory(a, b, limits)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e6)


def bench_ik(repeats: int, rng: np.random.Generator) -> tuple[float, float]:
    from motion.collision import ArmCollision
    from motion.ik import solve_pose
    from motion.z1_kinematics import Z1Kinematics

    kin = Z1Kinematics()
    collision = ArmCollision(kin.copy())
    times, ok = [], 0
    for _ in range(repeats):
        q = kin.random_configuration(rng)
        while collision.self_collision(q):
            q = kin.random_configuration(rng)
        T = kin.fk(q)
        t0 = time.perf_counter()
        result = solve_pose(kin, T, rng=rng)
        times.append(time.perf_counter() - t0)
        ok += result.success
    return float(np.median(times) * 1e6), ok / repeats


def main(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="geff bench planning", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats (smoke run)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ompl-budget", type=float, default=2.0, help="seconds per OMPL plan")
    parser.add_argument("--ompl-plans", type=int, default=100, help="OMPL plans (default 100)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    reps = 3 if args.quick else 9
    a200, f200 = bench_grid(200, reps, rng)
    a400, f400 = bench_grid(400, reps, rng)
    replan400 = bench_replan(400, reps, rng)
    # At least 100 plans: a 99 % success rate cannot be told from 100 % with fewer.
    ompl_ms, ompl_rate, searched = bench_ompl(5 if args.quick else args.ompl_plans, rng, args.ompl_budget)
    ik_us, ik_rate = bench_ik(50 if args.quick else 300, rng)
    return {
        "astar_ms_200x200": round(a200, 2),
        "astar_ms_400x400": round(a400, 2),
        "astar_found_rate": round((f200 + f400) / 2, 3),
        "astar_replan_ms_400x400": round(replan400, 2),
        "ompl_median_ms": round(ompl_ms, 2),
        "ompl_success_rate": round(ompl_rate, 3),
        "ompl_searched_plans": searched,
        "ompl_plans": 5 if args.quick else args.ompl_plans,
        "ruckig_us": round(bench_ruckig(50 if args.quick else 500, rng), 1),
        "ik_us": round(ik_us, 1),
        "ik_success_rate": round(ik_rate, 3),
        "seed": args.seed,
    }
