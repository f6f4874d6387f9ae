"""Each skill's decisions, on small doubles of the robot, perception and planners.

The same skills run on the simulated robot in test_skills_sim.py; here every branch is cheap to
reach: target not found, blocked path, slipped grasp, faults, pre-emption.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from skills_fakes import cluster_at, run_scene, scene_context

from motion.planners import PlanningError
from skills import keys
from skills.explore import Explore
from skills.grasp import OpenPushCloseGrasp, Regrasp
from skills.navigate_to import NavigateTo, facing_error
from skills.part_query import PartQuery
from skills.recoveries import RecoveryNode
from skills.search_object import LOOK_FRAMES, SearchObject
from skills.wrist_multiview import WristMultiview


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def bb(key):
    return py_trees.blackboard.Blackboard.get(key) if py_trees.blackboard.Blackboard.exists(key) else None


def set_bb(key, value):
    py_trees.blackboard.Blackboard.set(key, value)


def test_navigate_to_arrives_facing_the_receptacle():
    ctx, clock, events = scene_context()
    ctx.perception.add("table", cluster_at(3.0, 1.0, 0.4, label="table"))
    nav = NavigateTo(ctx, "table")
    assert run_scene(nav, ctx, clock, 60.0) == Status.SUCCESS
    T = ctx.T_map_base()
    goal = bb(keys.BASE_GOAL)
    assert np.hypot(*(T[:2, 3] - goal[:2, 3])) <= ctx.config.goal_tolerance_xy
    assert abs(facing_error(T, (3.0, 1.0))) <= ctx.config.goal_tolerance_yaw
    assert bb(keys.RECEPTACLE_CLUSTER).label == "table"
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_navigate_to_fails_when_the_target_is_not_found():
    ctx, clock, _ = scene_context()
    nav = NavigateTo(ctx, "piano")
    assert run_scene(nav, ctx, clock, 5.0) == Status.FAILURE
    assert nav.failure_reason == "target not found: 'piano'"
    assert bb(keys.FAILURE) == {"skill": "NavigateTo", "reason": "target not found: 'piano'"}


def test_navigate_to_uses_what_explore_saw():
    ctx, clock, _ = scene_context()
    set_bb(keys.SEEN_TARGETS, {"table": cluster_at(2.0, 0.0, 0.4)})
    assert run_scene(NavigateTo(ctx, "table"), ctx, clock, 60.0) == Status.SUCCESS


def test_navigate_to_stops_and_replans_when_a_person_blocks_the_path():
    ctx, clock, events = scene_context()
    ctx.perception.add("table", cluster_at(4.0, 0.0, 0.4))
    nav = NavigateTo(ctx, "table")
    run_scene(nav, ctx, clock, 3.0)
    assert nav.status == Status.RUNNING and ctx.base.x > 0.2
    grid = ctx.perception.grid()
    for x in np.arange(ctx.base.x + 0.3, 3.6, 0.1):  # a person steps onto the path ahead
        ctx.perception.lethal_cells.add(grid.cell_of(x, 0.0))
    x_blocked = ctx.base.x
    assert run_scene(nav, ctx, clock, 10.0) == Status.FAILURE
    assert any(e == "base_plan" and f["status"] == "blocked" for e, f in events)
    assert nav.failure_reason.startswith("path blocked")
    assert ctx.base.x < x_blocked + 0.6  # it stopped in front of the person
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def _facing_only(x, y, target):
    """What the planners return when no pose within the arm's reach is free."""
    from motion.base_goal import StandoffGoal

    return StandoffGoal(
        x, y, math.atan2(target[1] - y, target[0] - x), target=np.array([*target, 0.4]), within_reach=False
    )


def test_navigate_to_waits_when_only_a_far_pose_is_free_and_then_fails_without_moving():
    """A person stands where the robot would: stopping 2 m away is not arriving."""
    ctx, clock, events = scene_context()
    ctx.perception.add("table", cluster_at(3.0, 0.0, 0.4, label="table"))
    ctx.planners.standoff_pose = lambda *args: _facing_only(1.0, 0.0, (3.0, 0.0))
    nav = NavigateTo(ctx, "table")
    patience = ctx.config.blocked_patience
    run_scene(nav, ctx, clock, patience / 2)
    assert nav.status == Status.RUNNING  # still waiting for the way to clear
    assert run_scene(nav, ctx, clock, patience) == Status.FAILURE
    assert nav.failure_reason.startswith(
        "no free pose within reach of 'table': the nearest free pose facing it is 2.0 m"
    )
    assert abs(ctx.base.x) < 0.05 and ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)
    assert sum(1 for e, _ in events if e == "standoff_blocked") == 1


def test_navigate_to_goes_on_once_a_pose_within_reach_frees_up():
    ctx, clock, events = scene_context()
    ctx.perception.add("table", cluster_at(3.0, 0.0, 0.4, label="table"))
    reach = ctx.planners.standoff_pose
    calls = []

    def blocked_then_free(*args):
        calls.append(ctx.clock.now())
        return _facing_only(1.0, 0.0, (3.0, 0.0)) if len(calls) < 4 else reach(*args)

    ctx.planners.standoff_pose = blocked_then_free
    assert run_scene(NavigateTo(ctx, "table"), ctx, clock, 60.0) == Status.SUCCESS
    assert len(calls) == 4 and calls[-1] - calls[0] >= 3 * ctx.config.replan_period - 1e-9
    assert np.hypot(ctx.base.x - 3.0, ctx.base.y) < 1.3  # at the reach standoff, not 2 m off


def test_navigate_to_accepts_a_near_pose_that_only_faces_the_target():
    """A tall shelf the arm cannot reach from anywhere: facing it from beside it is arriving."""
    ctx, clock, _ = scene_context()
    ctx.perception.add("shelf", cluster_at(3.0, 0.0, 0.4, label="shelf"))
    ctx.planners.standoff_pose = lambda *args: _facing_only(2.0, 0.0, (3.0, 0.0))
    assert run_scene(NavigateTo(ctx, "shelf"), ctx, clock, 60.0) == Status.SUCCESS
    assert abs(ctx.base.x - 2.0) <= ctx.config.goal_tolerance_xy


def test_driver_fault_mid_navigation_stops_the_base_and_is_the_reason():
    ctx, clock, _ = scene_context()
    ctx.perception.add("table", cluster_at(4.0, 0.0, 0.4))
    nav = NavigateTo(ctx, "table")
    run_scene(nav, ctx, clock, 3.0)
    assert ctx.base.commanded_velocity() != (0.0, 0.0, 0.0)
    ctx.base.fault_reason = "state stale for 0.12 s"
    nav.tick_once()
    assert nav.status == Status.FAILURE
    assert nav.failure_reason == "base fault: state stale for 0.12 s"
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_perception_unreachable_fails_and_marks_health():
    ctx, clock, _ = scene_context()
    ctx.perception.down = True
    nav = NavigateTo(ctx, "table")
    assert run_scene(nav, ctx, clock, 1.0) == Status.FAILURE
    assert nav.failure_reason.startswith("perception unreachable")
    assert ctx.health.perception_error


def test_explore_looks_round_then_drives_to_frontiers_until_the_targets_are_seen():
    ctx, clock, events = scene_context(frontiers=[(1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    ctx.perception.add("table", cluster_at(3.0, 1.0, 0.4), visible_after=40)  # not from the start pose
    explore = Explore(ctx, until=["table"], timeout=60.0)
    assert run_scene(explore, ctx, clock, 60.0) == Status.SUCCESS
    assert "table" in bb(keys.SEEN_TARGETS)
    names = [e for e, _ in events]
    assert "explore_spin" in names and "frontier" in names
    assert names.index("explore_spin") < names.index("frontier")
    assert set(ctx.planners.homes) == {(0.0, 0.0)}  # every frontier ranked from where it began
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_explore_that_sees_its_target_while_looking_round_drives_nowhere():
    ctx, clock, events = scene_context(frontiers=[(1.0, 0.0)])
    ctx.perception.add("table", cluster_at(-2.0, 0.0, 0.4), visible_after=5)  # behind the robot
    explore = Explore(ctx, until=["table"], timeout=60.0)
    assert run_scene(explore, ctx, clock, 60.0) == Status.SUCCESS
    names = [e for e, _ in events]
    assert "explore_spin" in names and "frontier" not in names


def test_explore_that_sees_its_target_at_once_neither_turns_nor_drives():
    ctx, clock, events = scene_context(frontiers=[(1.0, 0.0)])
    ctx.perception.add("table", cluster_at(2.0, 0.0, 0.4))
    explore = Explore(ctx, until=["table"], timeout=60.0)
    assert run_scene(explore, ctx, clock, 60.0) == Status.SUCCESS
    names = [e for e, _ in events]
    assert "explore_done" in names and "explore_spin" not in names and "frontier" not in names


def test_explore_fails_when_frontiers_run_out_before_the_target_is_seen():
    ctx, clock, _ = scene_context(frontiers=[(0.5, 0.0)])
    explore = Explore(ctx, until=["piano"], timeout=60.0)
    assert run_scene(explore, ctx, clock, 60.0) == Status.FAILURE
    assert "not seen: piano" in explore.failure_reason


def test_explore_tries_a_frontier_blocked_by_someone_passing_again_before_giving_up():
    from skills_fakes import ScenePerception

    class NextRoom(ScenePerception):  # the table is seen only from beyond the doorway
        def locate(self, text, negatives=None, eps=None, min_samples=None):
            return [cluster_at(3.0, 0.0, 0.4)] if text == "table" and ctx.base.x > 1.5 else []

    ctx, clock, events = scene_context(frontiers=[(2.0, 0.0)])
    ctx.perception = NextRoom()
    grid = ctx.perception.grid()
    doorway = {grid.cell_of(1.0, y) for y in np.arange(-0.3, 0.31, 0.1)}
    ctx.perception.lethal_cells |= doorway  # a person stands in the doorway
    explore = Explore(ctx, until=["table"], timeout=90.0)
    run_scene(explore, ctx, clock, 20.0)  # the look round (12.6 s), then the blocked drive
    assert explore.status == Status.RUNNING
    assert any(e == "frontier_retry" for e, _ in events)
    ctx.perception.lethal_cells -= doorway  # ... and walks on
    assert run_scene(explore, ctx, clock, 60.0) == Status.SUCCESS
    assert [e for e, _ in events].count("frontier_abandoned") >= 1


def test_explore_gives_up_on_a_frontier_that_stays_blocked():
    from skills.explore import FRONTIER_RETRIES

    ctx, clock, events = scene_context(frontiers=[(2.0, 0.0)])
    grid = ctx.perception.grid()
    ctx.perception.lethal_cells |= {grid.cell_of(1.0, y) for y in np.arange(-0.3, 0.31, 0.1)}
    explore = Explore(ctx, until=["table"], timeout=90.0)
    assert run_scene(explore, ctx, clock, 90.0) == Status.FAILURE
    assert "explored everything reachable" in explore.failure_reason
    assert [e for e, _ in events].count("frontier_retry") == FRONTIER_RETRIES


def test_explore_times_out_on_the_run_clock():
    ctx, clock, _ = scene_context(frontiers=[(40.0, 0.0)])
    explore = Explore(ctx, until=["piano"], timeout=5.0)
    assert run_scene(explore, ctx, clock, 60.0) == Status.FAILURE
    assert "timed out after 5 s" in explore.failure_reason
    assert clock.now() < 6.0


def test_search_object_finds_the_object_on_the_receptacle():
    ctx, clock, _ = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, cluster_at(1.0, 0.0, 0.4, size=0.8, label="table"))
    ctx.perception.add("mug", cluster_at(1.1, 0.1, 0.85, size=0.1, label="mug"))
    assert run_scene(SearchObject(ctx, "mug", within="table"), ctx, clock, 10.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER).label == "mug"


def test_search_object_ignores_matches_far_from_the_receptacle_and_looks_around_before_failing():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, cluster_at(1.0, 0.0, 0.4, size=0.8, label="table"))
    ctx.perception.add("mug", cluster_at(-3.0, 2.0, 0.85, size=0.1, label="mug"))
    search = SearchObject(ctx, "mug", within="table")
    assert run_scene(search, ctx, clock, 60.0) == Status.FAILURE
    assert search.failure_reason.startswith("object not found: 'mug' on/near 'table'")
    # turns measured from the direction facing the receptacle: +0.6, then 1.2 back to -0.6
    assert search.looked_from[:2] == ["turn +0.60", "turn -0.60"]
    raised = search.looked_from[2:]  # then the wrist camera over each cell of the table's top in reach
    assert raised and all(v.startswith("raise (") for v in raised) and len(set(raised)) == len(raised)
    assert ctx.base.yaw == pytest.approx(-0.6, abs=0.1)
    assert ctx.wrist_camera.count == len(raised)
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0) and not ctx.arm.is_moving()


def _looks_only_from_a_raised_body(ctx) -> None:
    """The arm plans a camera look only with the body raised more than 0.1 m (a high counter)."""
    standing_z = float(ctx.T_map_base()[2, 3])
    look_at = ctx.planners.arm_look_at

    def high_look_at(T_map_base, q0, point, distance, elevation, azimuth, cancel):
        if T_map_base[2, 3] < standing_z + 0.1:
            raise PlanningError("no arm plan: no IK")
        return look_at(T_map_base, q0, point, distance, elevation, azimuth, cancel)

    ctx.planners.arm_look_at = high_look_at


def test_the_raised_look_out_of_reach_where_the_body_stands_is_taken_from_its_stance():
    ctx, clock, events = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, cluster_at(1.0, 0.0, 0.8, size=0.4, label="counter"))  # top ~1 m
    _looks_only_from_a_raised_body(ctx)
    search = SearchObject(ctx, "mug", within="counter")
    assert run_scene(search, ctx, clock, 60.0) == Status.FAILURE  # nothing there
    assert any(v.startswith("raise (") for v in search.looked_from)
    heights = [f["height"] for e, f in events if e == "stand"]
    assert heights and heights[0] == pytest.approx(0.16)  # stood up for the look over the counter
    assert ctx.wrist_camera.count >= 1  # and looked from there


def test_search_object_finds_an_object_seen_only_after_turning():
    ctx, clock, _ = scene_context()
    set_bb(keys.RECEPTACLE_CLUSTER, cluster_at(1.0, 0.0, 0.4, size=0.8))
    # visible only after more frames than the first viewpoint integrates
    ctx.perception.add("mug", cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"), visible_after=LOOK_FRAMES)
    search = SearchObject(ctx, "mug")
    assert run_scene(search, ctx, clock, 30.0) == Status.SUCCESS
    assert search.looked_from == ["turn +0.60"]


def test_wrist_multiview_integrates_one_wrist_frame_per_view():
    ctx, clock, _ = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1))
    assert run_scene(WristMultiview(ctx, views=3), ctx, clock, 30.0) == Status.SUCCESS
    assert bb(keys.VIEWS_DONE) == 3
    assert [f.camera for f in ctx.perception.frames] == ["wrist"] * 3


def test_wrist_multiview_fails_when_no_view_is_reachable():
    ctx, clock, _ = scene_context()
    ctx.planners.arm_reachable = False
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1))
    view = WristMultiview(ctx, views=2)
    assert run_scene(view, ctx, clock, 10.0) == Status.FAILURE
    assert view.failure_reason.startswith("only 0 of 2 wrist views reachable")


def test_wrist_multiview_needs_an_object_first():
    ctx, clock, _ = scene_context()
    view = WristMultiview(ctx)
    assert run_scene(view, ctx, clock, 1.0) == Status.FAILURE
    assert "run search_object first" in view.failure_reason


def test_wrist_views_out_of_reach_where_the_body_stands_are_taken_again_from_the_objects_stance():
    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.95, size=0.1, label="mug"))  # a high counter
    _looks_only_from_a_raised_body(ctx)
    view = WristMultiview(ctx, views=3)
    assert run_scene(view, ctx, clock, 60.0) == Status.SUCCESS, view.failure_reason
    names = [e for e, _ in events if e in ("view_skipped", "stand", "wrist_view")]
    assert names == ["view_skipped"] * 3 + ["stand"] + ["wrist_view"] * 3
    assert bb(keys.VIEWS_DONE) == 3 and not view.skipped


def test_wrist_views_do_not_move_the_body_when_they_reach_from_where_it_stands():
    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.95, size=0.1, label="mug"))
    assert run_scene(WristMultiview(ctx, views=3), ctx, clock, 60.0) == Status.SUCCESS
    assert "stand" not in [e for e, _ in events]


def test_part_query_writes_the_grasp_on_the_part():
    ctx, clock, _ = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    ctx.perception.parts["handle"] = cluster_at(1.05, 0.05, 0.85, size=0.02, label="handle")
    assert run_scene(PartQuery(ctx, "handle"), ctx, clock, 1.0) == Status.SUCCESS
    assert np.allclose(bb(keys.GRASP_PLAN).T_map_grasp[:3, 3], [1.05, 0.05, 0.85])
    assert bb(keys.PART_CLUSTER).label == "handle"


def test_part_query_fails_when_the_part_is_not_found():
    ctx, clock, _ = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    query = PartQuery(ctx, "spout")
    assert run_scene(query, ctx, clock, 1.0) == Status.FAILURE
    assert query.failure_reason == "part not found: 'spout' on 'mug'"


def test_part_query_without_a_part_grasps_the_centroid():
    ctx, clock, _ = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    assert run_scene(PartQuery(ctx, None), ctx, clock, 1.0) == Status.SUCCESS
    assert np.allclose(bb(keys.GRASP_PLAN).T_map_grasp[:3, 3], [1.0, 0.0, 0.85])


def test_a_grasp_out_of_reach_fails_for_its_reach_not_for_an_approach_the_geometry_refused():
    from motion.planners import PlanningError
    from skills.recoveries import is_final

    ctx, clock, _ = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="marker"))
    plan_from_above = ctx.planners.grasp_plan

    def grasp_plan(part, obj, T_map_base, q0, cancel, approach=None):
        if approach is None:  # the side the geometry prefers: a flat marker, jaws below the table
            raise PlanningError(
                "plan_grasp: the part fits between the jaws only where a jaw would go below the surface"
            )
        return plan_from_above(part, obj, T_map_base, q0, cancel, approach)

    ctx.planners.grasp_plan = grasp_plan
    ctx.planners.arm_reachable = False  # and no base pose achieves the top-down approach
    query = PartQuery(ctx, None)
    assert run_scene(query, ctx, clock, 5.0) == Status.FAILURE
    assert query.failure_reason == "no reachable grasp on the object: out of reach; no base pose achieves its approach"
    assert not is_final(query.failure_reason)  # a retry from elsewhere may reach it


def _fits_only_along(ctx, azimuth_ok):
    """The fake planners' grasp geometry for a tool whose grip the jaws fit from above or
    along the side approaches `azimuth_ok(azimuth)` allows (a tool lying across the view)."""
    from motion.grasp import azimuth_of
    from motion.planners import PlanningError

    plain = ctx.planners.grasp_plan

    def grasp_plan(part, obj, T_map_base, q0, cancel, approach=None):
        if approach is None or (approach[2] > -0.99 and not azimuth_ok(azimuth_of(approach))):
            raise PlanningError(
                "plan_grasp: the part fits between the jaws only where a jaw would go below the surface"
            )
        return replace(plain(part, obj, T_map_base, q0, cancel, approach), approach=np.asarray(approach))

    ctx.planners.grasp_plan = grasp_plan


def test_a_tool_across_the_view_is_grasped_along_its_grip_from_where_the_base_stands():
    """Straight ahead, the jaws fit nowhere; turned off the robot's side (the arm's yaw), they
    do, and that is tried before the base is asked to move."""
    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="spanner"))
    _fits_only_along(ctx, lambda azimuth: abs(azimuth) > 0.9)  # the robot looks along +x

    def grasp_reachable(T_map_base, q0, plan, cancel):  # top-down is out of reach: a high cart
        return "no IK for the gripper" if plan.approach[2] < -0.99 else None

    ctx.planners.grasp_reachable = grasp_reachable
    assert run_scene(PartQuery(ctx, None), ctx, clock, 1.0) == Status.SUCCESS
    approach = bb(keys.GRASP_PLAN).approach
    assert abs(np.arctan2(approach[1], approach[0])) == pytest.approx(1.0)
    refused = [f["approach"] for e, f in events if e == "grasp_refused"]
    assert refused[0] == "geometry's choice" and len(refused) >= 4  # the near approaches, each with why
    assert "grasp_reposition" not in [e for e, _ in events]


def test_a_part_too_wide_for_every_near_approach_is_refused_without_trying_skewed_ones():
    """The second pass extends reach; it does not re-measure a width: a skewed look at a cloud
    too wide for the jaws can find a thinner section that is not there."""
    from motion.planners import PlanningError

    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="teddy bear"))
    plain = ctx.planners.grasp_plan

    def grasp_plan(part, obj, T_map_base, q0, cancel, approach=None):
        if approach is None or approach[2] < -0.99 or abs(np.arctan2(approach[1], approach[0])) < 0.1:
            raise PlanningError("plan_grasp: part is 63 mm thick across the jaws at its narrowest")
        return plain(part, obj, T_map_base, q0, cancel, approach)  # a skewed approach "fits"

    ctx.planners.grasp_plan = grasp_plan
    query = PartQuery(ctx, None)
    assert run_scene(query, ctx, clock, 5.0) == Status.FAILURE
    assert (
        query.failure_reason
        == "no grasp on the object: plan_grasp: part is 63 mm thick across the jaws at its narrowest"
    )
    assert "grasp_candidate" not in [e for e, _ in events]


def test_after_a_reposition_the_approach_the_standoff_was_chosen_for_is_planned_again():
    from motion.base_goal import StandoffGoal
    from motion.grasp import side_approach

    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="spanner"))
    # along the grip from the tool's south end, a little off the standoff's heading: neither
    # straight ahead from there nor turned by one of the offsets part_query tries
    chosen = side_approach(np.pi / 2 + 0.25, 0.8)
    _fits_only_along(ctx, lambda azimuth: abs(azimuth - (np.pi / 2 + 0.25)) < 0.05)
    moved = []

    def grasp_standoff(grid, plan, robot_xy, standoff, cancel):
        moved.append(1)
        return StandoffGoal(1.0, -0.7, np.pi / 2, approach=chosen)

    def grasp_reachable(T_map_base, q0, plan, cancel):  # sideways, from the standoff only
        return None if T_map_base[1, 3] < -0.5 and plan.approach[2] > -0.99 else "no IK for the gripper"

    ctx.planners.grasp_standoff, ctx.planners.grasp_reachable = grasp_standoff, grasp_reachable
    query = PartQuery(ctx, None)
    assert run_scene(query, ctx, clock, 30.0) == Status.SUCCESS, query.failure_reason
    assert moved and np.allclose(bb(keys.GRASP_PLAN).approach, chosen)
    reposition = next(f for e, f in events if e == "grasp_reposition")
    assert np.allclose(reposition["approach"], chosen, atol=1e-3)


def test_part_query_keeps_the_body_where_it_stands_when_a_grasp_reaches_from_there():
    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    assert run_scene(PartQuery(ctx, None), ctx, clock, 1.0) == Status.SUCCESS
    assert bb(keys.GRASP_PLAN).body_height == 0.0
    assert {f["body_height"] for e, f in events if e == "grasp_candidate"} == {0.0}


def test_part_query_plans_from_the_objects_stance_when_nothing_reaches_from_where_the_body_stands():
    ctx, clock, events = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    standing_z = float(ctx.T_map_base()[2, 3])

    def grasp_reachable(T_map_base, q0, plan, cancel):  # a counter top only a raised body reaches
        return None if T_map_base[2, 3] > standing_z + 0.1 else "no IK for the gripper"

    ctx.planners.grasp_reachable = grasp_reachable
    assert run_scene(PartQuery(ctx, None), ctx, clock, 1.0) == Status.SUCCESS
    assert bb(keys.GRASP_PLAN).body_height == pytest.approx(0.16)  # the object's stance
    tried = [f["body_height"] for e, f in events if e == "grasp_candidate"]
    assert tried[0] == 0.0 and tried[-1] == pytest.approx(0.16)  # from where it stands first
    assert ctx.base.height_target == 0.0  # planning moved nothing: the grasp stands


def test_the_grasp_stands_at_its_plans_stance_before_the_arm_moves():
    ctx, clock, events = scene_context()
    _grasp_ready(ctx)
    set_bb(keys.GRASP_PLAN, replace(bb(keys.GRASP_PLAN), body_height=0.16))
    ctx.arm.object_q = -0.15
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.SUCCESS
    names = [e for e, _ in events]
    assert names.index("stand") < names.index("arm_follow")
    assert ctx.base.body_height() == pytest.approx(0.16, abs=0.005)


def _grasp_ready(ctx):
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    ctx.perception.parts["handle"] = cluster_at(1.05, 0.05, 0.85, size=0.02)
    query = PartQuery(ctx, "handle")
    query.tick_once()
    assert query.status == Status.SUCCESS


def test_grasp_succeeds_only_when_the_gripper_holds_something():
    ctx, clock, events = scene_context()
    _grasp_ready(ctx)
    ctx.arm.object_q = -0.15  # the jaws stop 20 mm apart at the TCP: the fake plan's part
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.SUCCESS
    assert bb(keys.GRASP_HELD) is True
    checks = [f for e, f in events if e == "grasp_check"]
    assert [c["when"] for c in checks] == ["after closing", "after lift"]


def test_a_grasp_with_no_straight_line_up_lifts_by_backing_out_along_its_push():
    ctx, clock, _ = scene_context()
    _grasp_ready(ctx)
    ctx.arm.object_q = -0.15  # the jaws stop 20 mm apart at the TCP: the fake plan's part
    plain = ctx.planners.grasp_plan

    def tilted_plan(part, obj, T_map_base, q0, cancel, approach=None):  # pushed down onto the part
        plan = plain(part, obj, T_map_base, q0, cancel, approach)
        pre = plan.T_map_grasp.copy()
        pre[:3, 3] += np.array([-0.07, 0.0, 0.07])
        return replace(plan, T_map_pregrasp=pre)

    line, lines = ctx.planners.arm_line, []

    def arm_line(T_map_base, q0, T, gripper, cancel):  # no straight vertical line from the grasp
        lines.append(np.asarray(T[:3, 3]).round(3).tolist())
        if gripper == 0.0 and abs(T[0, 3] - 1.05) < 1e-6:
            raise PlanningError("no straight gripper path")
        return line(T_map_base, q0, T, gripper, cancel)

    ctx.planners.grasp_plan, ctx.planners.arm_line = tilted_plan, arm_line
    _grasp_ready(ctx)
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.SUCCESS
    assert bb(keys.GRASP_HELD) is True
    assert lines[-1] == [0.98, 0.05, 0.92]  # the pre-grasp, after the vertical lifts failed
    # the fake plan lifts 10 cm: by all of it and by 10 - 6 cm; 10 - 7.2 cm is under MIN_LIFT
    assert len([p for p in lines if p[0] == 1.05 and p[2] > 0.85]) == 2


def test_no_lift_tried_rises_less_than_min_lift():
    from skills.grasp import MIN_LIFT

    ctx, clock, _ = scene_context()
    ctx.config = replace(ctx.config, lift_height=0.08)  # 40 % of it would be 3.2 cm
    ctx.arm.object_q = -0.15
    plain = ctx.planners.grasp_plan

    def plan_lifting_8_cm(part, obj, T_map_base, q0, cancel, approach=None):
        plan = plain(part, obj, T_map_base, q0, cancel, approach)
        lift = plan.T_map_grasp.copy()
        lift[2, 3] += 0.08
        return replace(plan, T_map_lift=lift)

    ctx.planners.grasp_plan = plan_lifting_8_cm
    line, lifts = ctx.planners.arm_line, []

    def arm_line(T_map_base, q0, T, gripper, cancel):  # no straight line up at all
        if gripper == 0.0:
            lifts.append(float(T[2, 3]))
            raise PlanningError("no straight gripper path")
        return line(T_map_base, q0, T, gripper, cancel)

    ctx.planners.arm_line = arm_line
    _grasp_ready(ctx)
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.FAILURE
    assert grasp.failure_reason.startswith("cannot lift")
    grasp_z = 0.85  # the fake plan's grasp, at the part's centroid
    assert [round(z - grasp_z, 3) for z in lifts] == [0.08, 0.04]  # not 3.2 cm; no back-out: level
    assert all(z - grasp_z >= MIN_LIFT - 1e-9 for z in lifts)
    assert bb(keys.GRASP_HELD) is False


def test_grasp_on_empty_air_fails_as_slipped():
    ctx, clock, _ = scene_context()
    _grasp_ready(ctx)
    ctx.arm.object_q = None
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.FAILURE
    assert grasp.failure_reason.startswith("grasp slipped after closing")
    assert bb(keys.GRASP_HELD) is False


def test_grasp_that_slips_during_the_lift_fails_and_regrasp_recovers():
    ctx, clock, events = scene_context()
    _grasp_ready(ctx)
    ctx.arm.object_q = -0.15  # the jaws stop 20 mm apart at the TCP: the fake plan's part
    grasp = OpenPushCloseGrasp(ctx)
    node = RecoveryNode("grasp", grasp, [Regrasp(ctx)])
    slipped = {"done": False}

    def slip_once():  # the object drops out when the lift starts, the first time only
        if grasp.current_action() == "Lift" and not slipped["done"]:
            slipped["done"] = True
            ctx.arm.gripper_q, ctx.arm.gripper_tau = 0.0, 0.0

    for _ in range(600):
        node.tick_once()
        slip_once()
        ctx.base.advance(0.1)
        ctx.arm.advance(0.1)
        clock.advance(0.1)
        if node.status != Status.RUNNING:
            break
    assert node.status == Status.SUCCESS
    assert node.recovered_with == ["Regrasp"]
    assert any(e == "skill_failure" and f["reason"].startswith("grasp slipped after lift") for e, f in events)


def test_grasp_preempted_mid_motion_holds_the_arm():
    ctx, clock, _ = scene_context()
    _grasp_ready(ctx)
    grasp = OpenPushCloseGrasp(ctx)
    for _ in range(200):
        grasp.tick_once()
        ctx.arm.advance(0.1)
        clock.advance(0.1)
        if ctx.arm.is_moving():
            break
    assert ctx.arm.is_moving()
    grasp.stop(Status.INVALID)
    assert not ctx.arm.is_moving()


def test_arm_fault_mid_grasp_fails_with_the_fault():
    ctx, clock, _ = scene_context()
    _grasp_ready(ctx)
    grasp = OpenPushCloseGrasp(ctx)
    run_scene(grasp, ctx, clock, 1.0)
    ctx.arm.fault_reason = "joint 2 over-current"
    grasp.tick_once()
    assert grasp.status == Status.FAILURE and grasp.failure_reason == "arm fault: joint 2 over-current"
    assert not ctx.arm.is_moving()


def test_facing_error_is_signed_and_wrapped():
    from drivers.transforms import se2

    assert facing_error(se2(0, 0, 0), (1, 1)) == pytest.approx(math.pi / 4)
    assert facing_error(se2(0, 0, 3.0), (-1, -1)) == pytest.approx(math.remainder(-3 * math.pi / 4 - 3.0, math.tau))


def test_a_frame_perception_rejects_is_skipped_not_fatal():
    from perception.types import PerceptionError

    ctx, clock, events = scene_context()
    ctx.perception.add("table", cluster_at(3.0, 1.0, 0.4, label="table"))
    calls = {"n": 0}
    integrate = ctx.perception.integrate

    def picky(frame):
        calls["n"] += 1
        if calls["n"] == 2:  # a frame while driving (the first found the table)
            raise PerceptionError(f"frame {frame.frame_id}: depth has no valid pixel (all 0 or NaN)")
        integrate(frame)

    ctx.perception.integrate = picky
    assert run_scene(NavigateTo(ctx, "table"), ctx, clock, 60.0) == Status.SUCCESS
    assert any(e == "frame_rejected" for e, _ in events)


def test_wrist_multiview_replaces_a_coarse_object_cluster_by_the_one_its_fine_views_give():
    ctx, clock, _ = scene_context()
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    refined = cluster_at(1.1, 0.1, 0.87, size=0.1, label="mug")
    ctx.perception.add("mug", refined)
    assert run_scene(WristMultiview(ctx, views=3), ctx, clock, 30.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER) is refined


def test_wrist_multiview_keeps_the_object_when_the_only_match_is_elsewhere():
    ctx, clock, _ = scene_context()
    coarse = cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug")
    set_bb(keys.OBJECT_CLUSTER, coarse)
    ctx.perception.add("mug", cluster_at(1.0, 0.5, 0.85, size=0.1, label="mug"))  # another spot
    assert run_scene(WristMultiview(ctx, views=3), ctx, clock, 30.0) == Status.SUCCESS
    assert bb(keys.OBJECT_CLUSTER) is coarse


def test_grasp_moves_carry_the_commanded_opening_not_the_measured_one():
    """The gripper reads a hair past closed (+3e-6 rad, outside [-pi/2, 0]) while the moves are
    planned: the pre-grasp and push trajectories still carry the plan's opening, so no move is
    refused for a gripper value outside the limits."""
    ctx, clock, _ = scene_context()
    _grasp_ready(ctx)
    ctx.arm.object_q = -0.15  # the jaws stop 20 mm apart at the TCP: the fake plan's part
    planners = ctx.planners
    grippers: dict[str, float] = {}
    arm_to_pose, arm_line = planners.arm_to_pose, planners.arm_line

    def record_pose(T_map_base, q0, T, gripper, cancel):
        grippers.setdefault("pre-grasp", gripper)
        return arm_to_pose(T_map_base, q0, T, gripper, cancel)

    def record_line(T_map_base, q0, T, gripper, cancel):
        grippers.setdefault("push", gripper)
        return arm_line(T_map_base, q0, T, gripper, cancel)

    planners.arm_to_pose, planners.arm_line = record_pose, record_line
    measured = ctx.arm.gripper
    ctx.arm.gripper = lambda: (3e-6, 0.0) if "push" not in grippers else measured()  # type: ignore[method-assign]
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.SUCCESS
    opened = bb(keys.GRASP_PLAN).gripper_open
    assert grippers == {"pre-grasp": opened, "push": opened}
