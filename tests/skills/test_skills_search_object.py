"""SearchObject's viewpoints and choices, against scripted perception (skills_fakes).

The fake planners reach a point within 1 m of the base's xy and put a standoff for a cluster
`standoff` + half its size from it, towards the robot.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from py_trees.common import Status
from skills_fakes import ScenePerception, cluster_at, run_scene, scene_context

from perception.types import Cluster
from skills import keys
from skills.search_object import (
    SearchObject,
    hint_points,
    instances,
    near_receptacle,
    receptacle_footprint,
)


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def bb(key):
    return py_trees.blackboard.Blackboard.get(key) if py_trees.blackboard.Blackboard.exists(key) else None


def set_bb(key, value):
    py_trees.blackboard.Blackboard.set(key, value)


def box(lo, hi, label="table", score=0.9, n=40, points=None) -> Cluster:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts = np.random.default_rng(1).uniform(lo, hi, (n, 3)) if points is None else np.asarray(points, float)
    return Cluster((lo + hi) / 2, hi - lo, lo, hi, n, score, label, pts)


# -- the receptacle's footprint ------------------------------------------------------------------


def test_fragments_of_a_table_top_merge_into_one_footprint():
    seed = box([1.0, 0.4, 0.7], [1.3, 0.6, 0.75])  # what navigation saw from afar
    fragments = [box([0.9, -0.8, 0.7], [1.8, 0.3, 0.75]), box([1.0, 0.35, 0.7], [1.3, 0.8, 0.75])]
    other_table = box([4.0, 0.0, 0.7], [5.0, 1.0, 0.75])
    merged = receptacle_footprint(seed, [other_table, *fragments])
    assert merged.lower[:2] == pytest.approx([0.9, -0.8])
    assert merged.upper[:2] == pytest.approx([1.8, 0.8])
    mug = box([1.6, -0.7, 0.75], [1.7, -0.6, 0.85], label="mug")
    assert not near_receptacle(mug, seed, 0.6) and near_receptacle(mug, merged, 0.6)


def test_a_receptacle_with_no_located_cluster_nearby_stays_as_it_was():
    seed = box([1.0, 0.0, 0.7], [1.5, 0.5, 0.75])
    assert receptacle_footprint(seed, [box([4.0, 0.0, 0.7], [5.0, 1.0, 0.75])]) is seed
    assert receptacle_footprint(seed, []) is seed


@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(0.05, 1.0)), min_size=1, max_size=6))
@settings(max_examples=60, deadline=None)
def test_the_merged_footprint_holds_the_seed_and_every_fragment_it_took(specs):
    boxes = [box([x, y, 0.7], [x + w, y + w, 0.75]) for x, y, w in specs]
    seed = boxes[0]
    merged = receptacle_footprint(seed, boxes[1:])
    assert np.all(merged.lower <= seed.lower + 1e-9) and np.all(merged.upper >= seed.upper - 1e-9)
    assert merged.n_points >= seed.n_points


# -- weak hints and instances --------------------------------------------------------------------


def test_a_hint_is_the_best_weak_point_over_the_receptacle_and_its_neighbours():
    table = box([1.0, -0.5, 0.7], [2.0, 0.5, 0.75])
    points = np.array([[1.5, 0.2, 0.8], [1.55, 0.22, 0.8], [1.9, -0.4, 0.8], [5.0, 5.0, 0.8], [1.5, 0.2, 0.1]])
    scores = np.array([0.7, 0.45, 0.5, 0.99, 0.9])
    hint = hint_points(points, scores, table, radius=0.3)
    assert hint.tolist() == [[1.5, 0.2, 0.8], [1.55, 0.22, 0.8]]  # far point and floor point out
    assert hint_points(points, np.full(5, 0.2), table, radius=0.3) is None


def test_a_few_points_beside_the_best_candidate_are_not_another_instance():
    mug = cluster_at(1.0, 0.0, 0.8, size=0.1, label="mug")
    bleed = Cluster(
        np.array([1.3, 0.0, 0.75]),
        np.zeros(3),
        np.array([1.3, 0, 0.75]),
        np.array([1.3, 0, 0.75]),
        6,
        0.8,
        "mug",
        np.zeros((6, 3)),
    )
    second = cluster_at(2.0, 0.5, 0.8, size=0.1, label="mug")
    assert instances([mug, bleed, second], 0.25) == [mug, second]


def test_a_flat_patch_of_the_top_that_out_scores_the_mug_does_not_lead():
    patch = Cluster(
        np.array([1.3, 0.0, 0.9]),
        np.array([0.1, 0.08, 0.002]),
        np.array([1.25, -0.04, 0.899]),
        np.array([1.35, 0.04, 0.901]),
        9,
        0.9,
        "mug",
        np.zeros((9, 3)),
    )
    mug = cluster_at(1.0, 0.3, 0.95, size=0.1, label="mug")
    assert instances([patch, mug], 0.25) == [mug]
    assert instances([patch], 0.25) == [patch]  # nothing stands up: the best there is


# -- the skill -----------------------------------------------------------------------------------


def test_an_object_beside_the_fragment_navigation_went_to_is_found_on_the_whole_table():
    ctx, clock, _ = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([0.9, 0.5, 0.7], [1.1, 0.6, 0.75]))
    ctx.perception.add("table", box([0.8, -0.8, 0.7], [1.6, 0.8, 0.75]))
    ctx.perception.add("mug", cluster_at(1.2, -0.6, 0.8, size=0.1, label="mug"))
    ctx.perception.integrate(ctx.head_camera.capture())  # the map navigation built
    search = SearchObject(ctx, "mug", within="table")
    assert run_scene(search, ctx, clock, 20.0) == Status.SUCCESS
    assert search.looked_from == []
    assert bb(keys.OBJECT_CLUSTER).label == "mug"


def test_a_search_started_facing_away_turns_to_the_receptacle_first():
    ctx, clock, _ = scene_context()
    ctx.base.yaw = 1.5  # a recovery left the robot looking left
    set_bb(keys.RECEPTACLE_CLUSTER, cluster_at(1.0, 0.0, 0.4, size=0.8, label="table"))

    class InView(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            facing = abs(math.remainder(ctx.base.yaw, math.tau)) < 0.3
            return super().locate(text) if (text != "mug" or facing) else []

    perception = InView()
    perception.add("mug", cluster_at(1.0, 0.1, 0.85, size=0.1, label="mug"))
    ctx.perception = perception
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 20.0) == Status.SUCCESS
    assert search.looked_from == ["face receptacle"]
    assert ctx.base.yaw == pytest.approx(0.0, abs=0.1)


def test_a_weak_hint_out_of_reach_is_looked_at_from_closer():
    ctx, clock, events = scene_context()
    table = box([1.5, -1.5, 0.7], [2.5, 1.5, 0.85])
    set_bb(keys.RECEPTACLE_CLUSTER, table)
    hint = np.array([[2.0, -1.3, 0.87], [2.02, -1.28, 0.87]])

    class SeenFromClose(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            close = np.hypot(ctx.base.x - 2.0, ctx.base.y + 1.3) < 1.0
            return super().locate(text) if (text != "screwdriver" or close) else []

    perception = SeenFromClose()
    perception.hints["screwdriver"] = (hint, np.array([0.5, 0.45]))
    perception.add("screwdriver", cluster_at(2.0, -1.3, 0.87, size=0.1, label="screwdriver"))
    ctx.perception = perception
    search = SearchObject(ctx, "screwdriver")
    assert run_scene(search, ctx, clock, 60.0) == Status.SUCCESS
    assert search.looked_from == ["turn +0.60", "turn -0.60", "hint (2.01, -1.29)"]  # turns first: cheaper
    assert "search_hint" in [e for e, _ in events]
    assert np.hypot(ctx.base.x - 2.0, ctx.base.y + 1.3) < 1.0
    assert bb(keys.OBJECT_CLUSTER).label == "screwdriver"


def test_no_hint_trip_without_weak_evidence():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, cluster_at(1.0, 0.0, 0.4, size=0.8, label="table"))
    ctx.perception.hints["mug"] = (np.array([[1.0, 0.0, 0.85]]), np.array([0.2]))
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.FAILURE
    assert "search_hint" not in [e for e, _ in events]


def test_an_instance_in_reach_is_preferred_to_a_better_one_that_is_not():
    ctx, clock, _ = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([0.5, -2.0, 0.7], [3.5, 2.0, 0.75]))
    far = cluster_at(3.0, 0.0, 0.8, size=0.1, label="mug", score=0.95)
    near = cluster_at(0.8, 0.2, 0.8, size=0.1, label="mug", score=0.8)

    class Two(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            return [far, near] if text == "mug" else []

    ctx.perception = Two()
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 20.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER) is near
    assert (ctx.base.x, ctx.base.y) == (0.0, 0.0)  # taken from where it stood


def test_an_object_out_of_reach_is_approached_and_looked_at_again():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([2.0, -0.5, 0.7], [3.5, 0.5, 0.75]))
    ctx.perception.add("mug", cluster_at(3.0, 0.0, 0.8, size=0.1, label="mug"))
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.SUCCESS
    assert [e for e, _ in events].count("object_approach") == 1
    assert np.hypot(ctx.base.x - 3.0, ctx.base.y) < 1.0


def test_a_flat_patch_approached_from_afar_gives_way_to_the_mug_that_stands_beside_it():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([2.0, -0.5, 0.7], [3.5, 0.5, 0.75]))
    patch = Cluster(
        np.array([3.0, 0.0, 0.75]),
        np.array([0.08, 0.08, 0.002]),
        np.array([2.96, -0.04, 0.749]),
        np.array([3.04, 0.04, 0.751]),
        9,
        0.9,
        "mug",
        np.zeros((9, 3)),
    )
    mug = cluster_at(3.0, 0.3, 0.8, size=0.1, label="mug", score=0.8)

    class FromNearer(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            if text != "mug":
                return []
            near = np.hypot(ctx.base.x - 3.0, ctx.base.y) < 1.5
            return [patch, mug] if near else [patch]  # only the patch answers from afar

    ctx.perception = FromNearer()
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER) is mug
    assert "object_switched" in [e for e, _ in events]


def test_an_object_no_free_pose_reaches_fails_after_the_other_viewpoints_with_that_reason():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([2.0, -0.5, 0.7], [3.5, 0.5, 0.75]))
    ctx.perception.add("mug", cluster_at(3.0, 0.0, 0.8, size=0.1, label="mug"))
    ctx.planners.standoff_pose = lambda *args: None  # nowhere free near it
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.FAILURE
    assert "no free base pose has it within the arm's reach" in search.failure_reason
    assert search.looked_from[:2] == ["turn +0.60", "turn -0.60"] and "object_approach" not in [e for e, _ in events]


def test_the_raised_wrist_camera_sweeps_the_receptacles_top_in_cells_nearest_first():
    ctx, clock, _ = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([1.0, -0.5, 0.7], [2.0, 0.5, 0.75], n=400))
    search = SearchObject(ctx, "mug")
    search.tick_once()
    targets = search.sweep_targets()
    # 1.0 x 1.0 m in 3 x 3 cells of a third of a metre, at the top's height
    assert len(targets) == 9 and all(t[2] == pytest.approx(0.75) for t in targets)
    assert targets[0] == pytest.approx([1 + 1 / 6, 0.0, 0.75])  # the near edge's middle cell
    distances = [round(float(np.hypot(t[0], t[1])), 9) for t in targets]
    assert distances == sorted(distances)


def test_the_sweep_looks_only_where_the_receptacles_top_points_are():
    ctx, clock, _ = scene_context()
    top = np.array([[1.1, 0.4, 0.74], [1.9, 0.4, 0.75], [1.5, 0.0, 0.1]])  # two top corners, a leg's foot
    set_bb(keys.RECEPTACLE_CLUSTER, box([1.0, -0.5, 0.0], [2.0, 0.5, 0.75], points=top))
    search = SearchObject(ctx, "mug")
    search.tick_once()
    cells = {(round(t[0], 2), round(t[1], 2)) for t in search.sweep_targets()}
    assert cells == {(1.17, 0.33), (1.83, 0.33)}


def test_a_receptacle_longer_than_the_arm_reaches_is_swept_by_walking_along_it():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([0.8, -0.3, 0.7], [1.4, 2.9, 0.75]))  # a 3.2 m bench beside the robot
    ctx.perception.add("marker", cluster_at(1.1, 2.7, 0.77, size=0.02, label="marker"), visible_after=10**6)
    search = SearchObject(ctx, "marker")
    assert run_scene(search, ctx, clock, 120.0) == Status.FAILURE
    walks = [v for v in search.looked_from if v.startswith("walk")]
    assert len(walks) == 2  # MAX_SWEEP_WALKS
    raised = [v for v in search.looked_from if v.startswith("raise")]
    assert len(raised) > 2 and len(set(raised)) == len(raised)  # every cell looked at once
    assert "search_walk" in [e for e, _ in events]


def test_an_object_just_out_of_reach_after_its_standoff_gets_a_short_straight_step():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([2.0, -0.5, 0.7], [3.5, 0.5, 0.75]))
    ctx.perception.add("mug", cluster_at(3.0, 0.0, 0.8, size=0.1, label="mug"))
    from motion.base_goal import StandoffGoal

    goal_xy = np.array([1.95, 0.0])  # 1.05 m off: reachable only from exactly there
    ctx.planners.standoff_pose = lambda *args: StandoffGoal(1.95, 0.0, 0.0, target=np.array([3.0, 0.0, 0.8]))
    ctx.planners.reachable = lambda T, p: bool(
        np.linalg.norm(np.asarray(p)[:2] - T[:2, 3]) < 1.1 or np.allclose(T[:2, 3], goal_xy)
    )
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.SUCCESS
    kinds = [f["kind"] for e, f in events if e == "object_approach"]
    assert kinds == ["standoff", "nudge"]
    assert np.hypot(ctx.base.x - 3.0, ctx.base.y) < 1.0
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_the_short_step_stops_short_of_whatever_is_in_front_of_the_body():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([2.0, -0.5, 0.7], [3.5, 0.5, 0.75]))
    ctx.perception.add("mug", cluster_at(3.0, 0.0, 0.8, size=0.1, label="mug"))
    from motion.base_goal import StandoffGoal

    ctx.planners.standoff_pose = lambda *args: StandoffGoal(1.95, 0.0, 0.0, target=np.array([3.0, 0.0, 0.8]))
    ctx.planners.reachable = lambda T, p: bool(np.allclose(T[:2, 3], [1.95, 0.0]))
    ctx.perception.obstacles = [[2.5, 0.0, 0.3]]  # the table's edge, 0.05 m ahead of the front at the goal
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.FAILURE
    assert "still out of the arm's reach" in search.failure_reason
    assert ctx.base.x < 2.0  # never crept closer


def test_an_approach_stopped_short_is_judged_from_where_the_base_stopped():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, box([2.0, -0.5, 0.7], [3.5, 0.5, 0.75]))
    ctx.perception.add("mug", cluster_at(3.0, 0.0, 0.8, size=0.1, label="mug"))
    ctx.perception.lethal_cells = {(50, j) for j in range(66, 69)}  # across the way at x 1.6-1.9
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 60.0) == Status.FAILURE
    assert "approach_stopped" in [e for e, _ in events]
    assert "still out of the arm's reach" in search.failure_reason
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_an_object_on_another_receptacle_of_the_same_name_is_searched_for_there():
    ctx, clock, events = scene_context()
    near_cart = box([0.8, -0.3, 0.0], [1.3, 0.3, 0.8], label="cart")
    far_cart = box([0.8, 3.7, 0.0], [1.3, 4.3, 0.8], label="cart")
    set_bb(keys.RECEPTACLE_CLUSTER, near_cart)  # the cart navigation chose
    screwdriver = cluster_at(1.0, 4.0, 0.82, size=0.05, label="screwdriver")

    class TwoCarts(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            if text == "cart":
                return [near_cart, far_cart]
            return [screwdriver] if text == "screwdriver" and ctx.base.y > 2.5 else []

    ctx.perception = TwoCarts()
    search = SearchObject(ctx, "screwdriver", within="cart")
    assert run_scene(search, ctx, clock, 120.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER) is screwdriver
    first_other = next(i for i, v in enumerate(search.looked_from) if v.startswith("another cart"))
    assert any(v.startswith("raise") for v in search.looked_from[:first_other])  # the first cart swept first
    assert [e for e, _ in events].count("search_next_receptacle") == 1


def test_a_search_gives_up_after_the_receptacles_it_may_search():
    ctx, clock, events = scene_context()
    carts = [box([0.8, y - 0.3, 0.0], [1.3, y + 0.3, 0.8], label="cart") for y in (0.0, 2.0, 4.0, 6.0)]
    set_bb(keys.RECEPTACLE_CLUSTER, carts[0])

    class FourCarts(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            return list(carts) if text == "cart" else []

    ctx.perception = FourCarts()
    search = SearchObject(ctx, "unicorn", within="cart")
    assert run_scene(search, ctx, clock, 400.0) == Status.FAILURE
    assert search.failure_reason.startswith("object not found: 'unicorn' on/near 'cart'")
    assert [e for e, _ in events].count("search_next_receptacle") == 2  # MAX_RECEPTACLES - 1


# -- a receptacle nobody has seen yet -------------------------------------------------------------


def _carts_and_one_out_of_sight(ctx, hidden_seen_south_of: float | None):
    """Two carts in view of the start; a third at y = -4 m, located once the base is south of
    `hidden_seen_south_of` (never, if None); the screwdriver on the third, seen from near it."""
    seen = [box([0.8, -0.3, 0.0], [1.3, 0.3, 0.8], label="cart"), box([0.8, 1.7, 0.0], [1.3, 2.3, 0.8], label="cart")]
    hidden = box([0.8, -4.3, 0.0], [1.3, -3.7, 0.8], label="cart")
    screwdriver = cluster_at(1.0, -4.0, 0.82, size=0.05, label="screwdriver")

    class ThreeCarts(ScenePerception):
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            out_of_sight = hidden_seen_south_of is None or ctx.base.y > hidden_seen_south_of
            if text == "cart":
                return list(seen) if out_of_sight else [*seen, hidden]
            return [screwdriver] if text == "screwdriver" and ctx.base.y < -2.5 else []

    ctx.perception = ThreeCarts()
    set_bb(keys.RECEPTACLE_CLUSTER, seen[0])  # the cart navigation chose
    return screwdriver


def test_a_search_that_found_nothing_on_the_carts_in_view_explores_for_another_and_searches_it():
    from skills.registry import make_step

    ctx, clock, events = scene_context(frontiers=[(1.0, -2.5)])
    screwdriver = _carts_and_one_out_of_sight(ctx, hidden_seen_south_of=-1.5)
    step = make_step("search_object", {"object": "screwdriver", "within": "cart"}, ctx)
    assert run_scene(step, ctx, clock, 400.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER) is screwdriver
    names = [e for e, _ in events]
    assert names.count("another_receptacle") == 1
    handed = next(f for e, f in events if e == "another_receptacle")
    assert handed["centroid"][1] == pytest.approx(-4.0)  # the cart nobody had searched, not a searched one


def test_when_exploration_shows_no_other_cart_the_search_fails_without_searching_the_same_carts_again():
    from skills.registry import make_step

    ctx, clock, events = scene_context(frontiers=[])
    _carts_and_one_out_of_sight(ctx, hidden_seen_south_of=None)
    step = make_step("search_object", {"object": "screwdriver", "within": "cart"}, ctx)
    assert run_scene(step, ctx, clock, 400.0) == Status.FAILURE
    assert "object not found: 'screwdriver' on/near 'cart'" in step.feedback_message
    failures = [f["reason"] for e, f in events if e == "skill_failure"]
    assert any("explored everything reachable" in r for r in failures)
    assert [e for e, f in events if e == "skill_start" and f["skill"] == "SearchObject"] == ["skill_start"] * 2
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)
