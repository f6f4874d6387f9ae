"""OMPL arm planning: obstacle avoidance, validity, cancellation, planner choice."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
import pytest

from motion.arm_planner import PLANNERS, ArmPlanner, ArmPlanningError
from motion.collision import ArmCollision, Box, CollisionScene
from motion.z1_kinematics import Z1Kinematics

LEFT = np.array([-1.0, 1.6, -1.2, -0.3, 0.0, 0.0])
RIGHT = np.array([1.0, 1.6, -1.2, -0.3, 0.0, 0.0])


def _box(centre, size) -> Box:
    T = np.eye(4)
    T[:3, 3] = centre
    return Box(np.asarray(size, dtype=float), T)


def _pillar_scene() -> CollisionScene:
    """A pillar in front of the arm, between the LEFT and RIGHT poses."""
    return CollisionScene(boxes=[_box([0.45, 0.0, 0.3], [0.2, 0.1, 0.6])])


def _wall_scene() -> CollisionScene:
    """A wall through the arm's base plane (y = 0) with only a slot at the base: no way across."""
    return CollisionScene(
        boxes=[
            _box([1.08, 0, 0], [2.0, 0.02, 4.0]),
            _box([-1.08, 0, 0], [2.0, 0.02, 4.0]),
            _box([0, 0, 1.2], [0.2, 0.02, 2.0]),
        ]
    )


def _dense_check(scene: CollisionScene, path: np.ndarray, step: float = 0.005) -> bool:
    checker = ArmCollision(Z1Kinematics(), scene_margin=0.0)
    checker.set_scene(scene, np.eye(4))
    for a, b in zip(path[:-1], path[1:]):
        n = int(np.ceil(np.max(np.abs(b - a)) / step))
        for k in range(n + 1):
            if checker.in_collision(a + (b - a) * k / n):
                return False
    return True


@pytest.fixture(scope="module")
def planner() -> ArmPlanner:
    p = ArmPlanner()
    p.set_scene(_pillar_scene())
    return p


def test_plan_goes_around_the_pillar(planner: ArmPlanner) -> None:
    assert not planner.segment_valid(LEFT, RIGHT)  # the straight move hits the pillar
    plan = planner.plan(LEFT, RIGHT, time_budget=5.0)
    assert plan.solved, plan
    assert np.allclose(plan.path[0], LEFT) and np.allclose(plan.path[-1], RIGHT)
    assert len(plan.path) >= 3
    assert all(planner.kinematics.within_limits(q) for q in plan.path)
    assert _dense_check(_pillar_scene(), plan.path)


def test_same_request_same_path(planner: ArmPlanner) -> None:
    first, second = planner.plan(LEFT, RIGHT, 5.0), planner.plan(LEFT, RIGHT, 5.0)
    assert first.solved and np.array_equal(first.path, second.path)


def test_free_straight_move_needs_no_search() -> None:
    plan = ArmPlanner().plan(LEFT, RIGHT, time_budget=1.0)
    assert plan.solved and len(plan.path) == 2


def test_invalid_start_and_goal_are_reported(planner: ArmPlanner) -> None:
    inside = np.array([0.0, 1.5, -1.0, -0.5, 0.0, 0.0])  # TCP in the pillar
    assert planner.plan(inside, RIGHT).status == "invalid_start"
    assert "scene_box_0" in planner.plan(LEFT, inside).detail
    beyond = LEFT.copy()
    beyond[1] = -0.5
    assert planner.plan(beyond, RIGHT).status == "invalid_start"
    with pytest.raises(ArmPlanningError, match="6 finite"):
        planner.plan(np.zeros(5), RIGHT)


def test_impossible_problem_times_out() -> None:
    planner = ArmPlanner()
    planner.set_scene(_wall_scene())
    start = np.array([-1.2, 2.5, -1.2, -0.3, 0.0, 0.0])
    goal = start * [-1, 1, 1, 1, 1, 1]
    assert planner.is_valid(start) and planner.is_valid(goal)
    plan = planner.plan(start, goal, time_budget=0.3)
    assert plan.status == "timeout" and plan.path is None


def test_cancel_from_another_thread_stops_planning() -> None:
    planner = ArmPlanner()
    planner.set_scene(_wall_scene())
    start = np.array([-1.2, 2.5, -1.2, -0.3, 0.0, 0.0])
    goal = start * [-1, 1, 1, 1, 1, 1]
    cancel = threading.Event()
    checks_at_start = planner.checks

    def cancel_once_planning() -> None:
        while planner.checks < checks_at_start + 200:
            time.sleep(0.001)
        cancel.set()

    threading.Thread(target=cancel_once_planning, daemon=True).start()
    result: dict = {}
    worker = threading.Thread(target=lambda: result.update(plan=planner.plan(start, goal, 120.0, cancel)))
    worker.start()
    worker.join(timeout=60.0)  # a generous guard against hanging, not a timing assertion
    assert not worker.is_alive()
    assert result["plan"].status == "cancelled" and result["plan"].path is None


def test_pre_cancelled_request_does_not_plan(planner: ArmPlanner) -> None:
    cancel = threading.Event()
    cancel.set()
    assert planner.plan(LEFT, RIGHT, 5.0, cancel).status == "cancelled"


@pytest.mark.parametrize("name", ["RRT", "KPIECE1", "BKPIECE1"])
def test_other_planners_by_name(name: str) -> None:
    planner = ArmPlanner(planner=name)
    planner.set_scene(_pillar_scene())
    plan = planner.plan(LEFT, RIGHT, time_budget=5.0)
    assert plan.solved and plan.planner == name
    assert _dense_check(_pillar_scene(), plan.path)


def test_unknown_planner_is_rejected() -> None:
    with pytest.raises(ArmPlanningError, match="unknown 'Dijkstra'"):
        ArmPlanner(planner="Dijkstra")
    assert "RRTConnect" in PLANNERS


def test_plan_to_position_reaches_the_point(planner: ArmPlanner) -> None:
    target = np.array([0.35, -0.35, 0.35])
    plan, ik = planner.plan_to_position(LEFT, target, approach=np.array([0.0, -1.0, 0.0]), time_budget=5.0)
    assert plan.solved and ik.success
    T = planner.kinematics.fk(plan.path[-1])
    np.testing.assert_allclose(T[:3, 3], target, atol=1e-3)


def test_planning_bench_reports_the_headline_keys() -> None:
    from motion.bench import main

    result = main(["--quick"])
    for key in (
        "astar_ms_200x200",
        "astar_ms_400x400",
        "astar_replan_ms_400x400",
        "ompl_median_ms",
        "ompl_success_rate",
        "ruckig_us",
        "ik_us",
        "ik_success_rate",
    ):
        assert key in result and np.isfinite(result[key])
    assert result["ompl_searched_plans"] > 0  # the table scene really needs planning
    assert 0.0 <= result["ompl_success_rate"] <= 1.0 and 0.0 <= result["ik_success_rate"] <= 1.0


def test_escape_radius_lets_an_arm_touching_the_scene_plan_out(planner: ArmPlanner) -> None:
    q_touch = LEFT.copy()
    T = planner.kinematics.fk(q_touch)
    scene = CollisionScene(boxes=[_box(T[:3, 3] + [0.0, 0.0, -0.05], [0.05, 0.05, 0.05])])  # under the TCP
    p = ArmPlanner(escape_start=False)
    p.set_scene(scene)
    assert p.plan(q_touch, RIGHT).status == "invalid_start"
    plan = p.plan(q_touch, RIGHT, time_budget=5.0, escape_radius=0.3)
    assert plan.solved
    assert p.is_valid(plan.path[-1]) and not p.is_valid(q_touch)  # strict again afterwards


def _clearances(p: ArmPlanner, path: np.ndarray, step: float = 0.005) -> list[float]:
    out = []
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out += [p.collision.scene_clearance(a + (b - a) * k / n) for k in range(n + 1)]
    return out


def test_a_start_touching_the_scene_plans_out_without_going_deeper() -> None:
    """The arm left against a counter (just after a push): the plan moves out of contact."""
    p = ArmPlanner()
    T = p.kinematics.fk(LEFT)
    top = T[2, 3] - 0.012  # the counter's top 12 mm under the TCP: the fixed jaw is in it
    p.set_scene(CollisionScene(boxes=[_box([T[0, 3], T[1, 3], top - 0.25], [0.4, 0.4, 0.5])]))
    start_clearance = p.collision.scene_clearance(LEFT)
    assert -0.03 < start_clearance < 0.0 and not p.is_valid(LEFT)
    plan = p.plan(LEFT, RIGHT, time_budget=5.0)
    assert plan.solved, plan.detail
    assert "escaped a start" in plan.detail
    clearances = _clearances(p, plan.path)
    assert min(clearances) >= start_clearance - 1e-6  # never deeper than it started
    assert p.is_valid(plan.path[-1]) and not p.is_valid(LEFT)  # the escape ends with the plan


def test_a_start_within_the_margin_of_a_distance_field_plans_out() -> None:
    """A perceived object (distance function: a ball under the gripper) just within the safety
    margin of the resting arm: a start that is touching nothing plans out."""
    p = ArmPlanner()
    centre = p.kinematics.fk(LEFT)[:3, 3] - [0.0, 0.0, 0.15]
    spheres, radii = p.collision.link_spheres(LEFT)
    radius = float(np.min(np.linalg.norm(spheres - centre, axis=1) - radii)) - 0.01  # 1 cm gap
    p.set_scene(CollisionScene(distance=lambda pts: np.linalg.norm(pts - centre, axis=1) - radius))
    assert 0.0 < p.collision.scene_clearance(LEFT) < p.scene_margin and not p.is_valid(LEFT)
    assert p.is_valid(RIGHT)
    plan = p.plan(LEFT, RIGHT, time_budget=5.0)
    assert plan.solved and "escaped a start" in plan.detail
    assert min(_clearances(p, plan.path)) >= p.collision.scene_clearance(LEFT) - 1e-6


def test_deep_or_self_colliding_starts_are_still_refused() -> None:
    p = ArmPlanner()
    p.set_scene(_pillar_scene())
    inside = np.array([0.0, 1.5, -1.0, -0.5, 0.0, 0.0])  # TCP 7 cm into the pillar: a wrong model
    plan = p.plan(inside, RIGHT)
    assert plan.status == "invalid_start" and "deep" in plan.detail
    folded = np.array([0.0, 0.0, -2.88, 0.0, 0.0, 0.0])
    if p.collision.self_collision(folded):
        assert p.plan(folded, RIGHT).status == "invalid_start"


def test_a_bounded_distance_field_decides_every_check_as_the_full_one_does() -> None:
    """A distance function that takes `max_distance` is asked only up to the largest sphere
    radius plus the margin; collision answers are those of the unbounded function."""
    kin = Z1Kinematics()
    centre = kin.fk(LEFT)[:3, 3] + [0.05, 0.0, -0.1]
    bounds: list[float] = []

    def full(pts: np.ndarray) -> np.ndarray:
        return np.linalg.norm(pts - centre, axis=1) - 0.08

    def bounded(pts: np.ndarray, max_distance: float | None = None) -> np.ndarray:
        d = full(pts)
        if max_distance is not None:
            bounds.append(max_distance)
            d[d >= max_distance] = np.inf
        return d

    a, b = ArmCollision(kin.copy(), scene_margin=0.02), ArmCollision(kin.copy(), scene_margin=0.02)
    a.set_scene(CollisionScene(distance=full), np.eye(4))
    b.set_scene(CollisionScene(distance=bounded), np.eye(4))
    rng = np.random.default_rng(5)
    answers = []
    for _ in range(300):
        q = kin.random_configuration(rng) if rng.uniform() < 0.5 else LEFT + rng.normal(0, 0.15, 6)
        answers.append(a.in_collision(q))
        assert b.in_collision(q) == answers[-1] and b.scene_collision(q) == a.scene_collision(q)
    assert any(answers) and not all(answers)
    assert bounds and max(bounds) < 0.1  # a few cm: the spheres' radius plus the margin


def _table_problem() -> tuple[ArmPlanner, np.ndarray, np.ndarray]:
    """The planning benchmark's cluttered table and a move across it that needs a search."""
    from motion.bench import table_scene
    from motion.ik import IKOptions, solve_position

    rng = np.random.default_rng(3)
    planner = ArmPlanner()
    planner.set_scene(table_scene(rng))
    ends = []
    for side in (1.0, -1.0):
        while True:
            p = rng.uniform([0.3, 0.15, 0.05], [0.7, 0.45, 0.25]) * [1.0, side, 1.0]
            ik = solve_position(
                planner.kinematics, p, None, options=IKOptions(max_seeds=4), rng=rng, is_valid=planner.is_valid
            )
            if ik.success and ik.q is not None:
                ends.append(ik.q)
                break
    assert not planner.segment_valid(*ends)
    return planner, ends[0], ends[1]


def test_a_plan_is_the_same_on_a_busy_machine() -> None:
    """Planned twice, the second time while other threads burn the CPU (and hold the GIL half
    the time): the same status and the same path, bit for bit. A budget in wall seconds fails
    this (the search and the simplifier get less done under load); the budget is in checks."""
    planner, start, goal = _table_problem()
    planner.wall_cap_factor = 1e4  # the safety net out of the way: the GIL makes these burners harsh
    checks = planner.checks
    quiet = planner.plan(start, goal, time_budget=0.06)
    needed = planner.checks - checks
    assert quiet.solved and quiet.detail != "straight segment is free"
    stop, burnt = threading.Event(), [0, 0, 0]

    def burn(k: int) -> None:
        while not stop.is_set():
            sum(i * i for i in range(2000))
            burnt[k] += 1

    burners = [threading.Thread(target=burn, args=(k,), daemon=True) for k in range(3)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # hand the GIL over often: the planner's callbacks wait for it
    for t in burners:
        t.start()
    try:
        checks, burnt_before = planner.checks, list(burnt)
        busy = planner.plan(start, goal, time_budget=0.06)
        during = [b - a for a, b in zip(burnt_before, burnt)]
    finally:
        stop.set()
        for t in burners:
            t.join()
        sys.setswitchinterval(interval)
    assert sum(during) > 0  # the burners really ran while it planned
    assert busy.status == quiet.status and planner.checks - checks == needed, (busy, busy.planning_time)
    assert np.array_equal(busy.path, quiet.path)


def test_the_check_budget_ends_a_hopeless_search_and_the_wall_cap_is_only_a_logged_net(caplog) -> None:
    planner = ArmPlanner(check_rate=2_000.0)
    planner.set_scene(_wall_scene())
    start = np.array([-1.2, 2.5, -1.2, -0.3, 0.0, 0.0])
    goal = start * [-1, 1, 1, 1, 1, 1]
    checks = planner.checks
    plan = planner.plan(start, goal, time_budget=0.5)  # 1000 checks
    assert plan.status == "timeout" and "wall-clock" not in plan.detail
    assert 1000 <= planner.checks - checks < 1300  # stops within an iteration of the budget
    capped = ArmPlanner(wall_cap_factor=1e-6)
    capped.set_scene(_wall_scene())
    with caplog.at_level("WARNING", logger="motion.arm_planner"):
        plan = capped.plan(start, goal, time_budget=0.5)
    assert plan.status == "timeout" and "wall-clock safety cap" in plan.detail
    assert any("wall-clock safety cap" in r.getMessage() for r in caplog.records)
    with pytest.raises(ArmPlanningError, match="check_rate"):
        ArmPlanner(check_rate=0.0)
