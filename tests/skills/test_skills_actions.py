"""The reusable actions (skills/actions/) through their public interface, on the fakes:
success, failure with a reason, pre-emption (motion stopped, job cancelled), and the run log
naming the skill and the action."""

from __future__ import annotations

import math
import threading

import numpy as np
import py_trees
import pytest
from hypothesis import given
from hypothesis import strategies as st
from py_trees.common import Status
from skills_fakes import cluster_at, run_scene, scene_context

from drivers.z1_model import ARM_UPPER
from skills import keys
from skills.actions import (
    ArmTo,
    DriveTo,
    Gripper,
    Joints,
    Look,
    LookAt,
    Perceive,
    Pose,
    Stand,
    TurnTo,
    joint_range_error,
    stance_for,
)
from skills.actions.stand import headroom
from skills.base import Do, Key, SkillFailure, SkillTree
from skills.worker import Cancelled, Worker


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def stopped(ctx) -> bool:
    return ctx.base.commanded_velocity() == (0.0, 0.0, 0.0) and not ctx.arm.is_moving()


# -- TurnTo ------------------------------------------------------------------------------------


def test_turn_to_a_yaw_stops_there():
    ctx, clock, _ = scene_context()
    turn = TurnTo(ctx, yaw=1.0)
    assert run_scene(turn, ctx, clock, 20.0) == Status.SUCCESS
    assert abs(math.remainder(ctx.base.yaw - 1.0, math.tau)) <= 0.05 and stopped(ctx)


def test_turn_to_face_a_point_and_by_an_angle():
    ctx, clock, _ = scene_context()
    assert run_scene(TurnTo(ctx, face=(0.0, 2.0), tolerance=0.02), ctx, clock, 20.0) == Status.SUCCESS
    assert abs(math.remainder(ctx.base.yaw - math.pi / 2, math.tau)) <= 0.02
    assert run_scene(TurnTo(ctx, by=-1.0, look=True), ctx, clock, 20.0) == Status.SUCCESS
    assert ctx.base.yaw == pytest.approx(math.pi / 2 - 1.0, abs=0.06)
    assert ctx.perception.frames, "look=True integrates head frames while turning"


def _person_at(ctx, x: float, y: float) -> None:
    """A standing person (a 0.4 m wide column of points answering "person") at (x, y)."""
    rng = np.random.default_rng(0)
    theta, z = rng.uniform(0, math.tau, 200), rng.uniform(0.2, 1.7, 200)
    points = np.column_stack([x + 0.2 * np.cos(theta), y + 0.2 * np.sin(theta), z])
    ctx.perception.hints["person"] = (points, np.full(200, 0.9))


def test_a_turn_in_place_is_refused_with_a_person_inside_the_bodys_sweep_and_nothing_moves():
    ctx, clock, events = scene_context()
    _person_at(ctx, 0.0, 0.62)  # beside the body: the lab visitor's 0.62 m, centre to centre
    turn = TurnTo(ctx, yaw=1.5)
    assert run_scene(turn, ctx, clock, 5.0) == Status.FAILURE
    assert turn.failure_reason.startswith("a person 0.42 m from the base: not turning in place")
    assert ctx.base.commands == [] or set(ctx.base.commands) == {(0.0, 0.0, 0.0)}
    assert ctx.base.yaw == 0.0 and "turn_refused" in [e for e, _ in events]


def test_a_turn_in_place_goes_ahead_when_the_person_stands_clear_of_the_sweep():
    ctx, clock, _ = scene_context()
    _person_at(ctx, 0.0, 1.2)
    assert run_scene(TurnTo(ctx, yaw=1.5), ctx, clock, 20.0) == Status.SUCCESS
    assert abs(math.remainder(ctx.base.yaw - 1.5, math.tau)) <= 0.05


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.0, 2.5), st.integers(0, 12), st.floats(0.0, 1.0))
def test_person_in_sweep_names_the_nearest_qualifying_point_or_nothing(x, y, z, n, score):
    from skills.actions.turn_to import PERSON_BAND, PERSON_MIN_POINTS, PERSON_SCORE, TURN_CLEARANCE, person_in_sweep

    points = np.tile([x, y, z], (n, 1))
    d = person_in_sweep(points, np.full(n, score), (0.0, 0.0))
    counts = (
        n >= PERSON_MIN_POINTS
        and score >= PERSON_SCORE
        and math.hypot(x, y) <= TURN_CLEARANCE
        and PERSON_BAND[0] <= z <= PERSON_BAND[1]
    )
    assert (d is not None) == counts
    if d is not None:
        assert d == pytest.approx(math.hypot(x, y))


def test_turn_to_reads_its_goal_when_it_starts():
    ctx, clock, _ = scene_context()
    goal = {"yaw": 0.5}
    turn = TurnTo(ctx, yaw=lambda: goal["yaw"])
    assert run_scene(turn, ctx, clock, 20.0) == Status.SUCCESS
    goal["yaw"] = -0.5
    assert run_scene(turn, ctx, clock, 20.0) == Status.SUCCESS
    assert ctx.base.yaw == pytest.approx(-0.5, abs=0.05)


def test_a_held_turn_fails_with_the_time_it_had_and_stops():
    ctx, clock, _ = scene_context()
    ctx.base.advance = lambda dt: None  # the base does not turn
    turn = TurnTo(ctx, by=1.0, timeout=2.0)
    assert run_scene(turn, ctx, clock, 10.0) == Status.FAILURE
    assert turn.failure_reason.startswith("could not turn: 0.00 of 1.00 rad") and stopped(ctx)


def test_a_base_fault_fails_the_turn_and_pre_emption_stops_it():
    ctx, clock, _ = scene_context()
    turn = TurnTo(ctx, yaw=3.0)
    run_scene(turn, ctx, clock, 0.5)
    assert turn.status == Status.RUNNING and ctx.base.commanded_velocity()[2] != 0.0
    turn.stop(Status.INVALID)
    assert stopped(ctx)
    run_scene(turn, ctx, clock, 0.5)
    ctx.base.fault_reason = "motor 3 over temperature"
    assert run_scene(turn, ctx, clock, 1.0) == Status.FAILURE
    assert turn.failure_reason == "base fault: motor 3 over temperature" and stopped(ctx)


# -- DriveTo -----------------------------------------------------------------------------------


def test_drive_to_arrives_within_its_tolerance_and_publishes_its_path():
    ctx, clock, events = scene_context()
    drive = DriveTo(ctx, goal=(2.0, 1.0), tolerance=0.2, publish_path=True)
    assert run_scene(drive, ctx, clock, 30.0) == Status.SUCCESS
    assert np.hypot(ctx.base.x - 2.0, ctx.base.y - 1.0) <= 0.2 and stopped(ctx)
    assert py_trees.blackboard.Blackboard.get(keys.BASE_PATH).shape[1] == 2
    assert any(e == "base_plan" and f["action"] == "DriveTo" for e, f in events)


def test_drive_to_fails_on_a_path_that_stays_blocked():
    ctx, clock, _ = scene_context()
    ctx.perception.lethal_cells = {(50, 60)}  # (1.0, 0.0) on the fake grid, on the straight line
    drive = DriveTo(ctx, goal=(2.0, 0.0))
    assert run_scene(drive, ctx, clock, 30.0) == Status.FAILURE
    assert drive.failure_reason == "path blocked to (2.00, 0.00)" and stopped(ctx)


def test_drive_to_fails_stuck_when_the_base_makes_no_progress():
    ctx, clock, _ = scene_context()
    ctx.base.blocked = True
    drive = DriveTo(ctx, goal=(2.0, 0.0), stall_time=3.0)
    assert run_scene(drive, ctx, clock, 30.0) == Status.FAILURE
    assert drive.failure_reason == "stuck: no progress for 3 s" and stopped(ctx)


def test_drive_to_folds_a_raised_arm_first_and_pre_emption_stops_the_base():
    ctx, clock, events = scene_context()
    ctx.arm._q = np.full(6, 0.5)
    drive = DriveTo(ctx, goal=(3.0, 0.0))
    run_scene(drive, ctx, clock, 0.3)
    assert ctx.arm.is_moving() and ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)
    run_scene(drive, ctx, clock, 3.0)
    assert np.allclose(ctx.arm.q(), 0.0) and ctx.base.commanded_velocity()[0] > 0.0
    drive.stop(Status.INVALID)
    assert stopped(ctx)
    assert ("action_preempted", "DriveTo") in [(e, f.get("action")) for e, f in events]


# -- ArmTo -------------------------------------------------------------------------------------


def test_arm_to_a_joint_goal_arrives_there():
    ctx, clock, _ = scene_context()
    arm = ArmTo(ctx, Joints([0.1, 0.5, -0.5, 0.0, 0.0, 0.0]))
    assert run_scene(arm, ctx, clock, 10.0) == Status.SUCCESS
    assert np.allclose(ctx.arm.q(), [0.1, 0.5, -0.5, 0.0, 0.0, 0.0])


def test_arm_to_a_joint_goal_out_of_range_fails_naming_the_joint_value_and_limit():
    ctx, clock, _ = scene_context()
    q = [0.0, 0.5, 0.4, 0.0, 0.0, 0.0]  # joint3 ranges over [-2.880, 0]
    arm = ArmTo(ctx, Joints(q))
    assert run_scene(arm, ctx, clock, 5.0) == Status.FAILURE
    assert arm.failure_reason == (
        f"joint goal out of range: joint3 = 0.400 rad is above its upper limit {ARM_UPPER[2]:.3f} rad"
    )
    assert "arm" not in ctx.planners.calls and not ctx.arm.is_moving()
    assert joint_range_error([0.0, -0.2, 0, 0, 0, 0]).startswith(
        "joint goal out of range: joint2 = -0.200 rad is below"
    )
    assert joint_range_error([0.0] * 5).startswith("joint goal must have 6 values")
    assert joint_range_error([0.0] * 6) is None


def test_arm_to_alternatives_takes_the_first_that_plans_and_else_reports_the_first_reason():
    ctx, clock, _ = scene_context()
    tried = []

    def look_at(T_map_base, q0, point, distance, elevation, azimuth, cancel):
        tried.append(distance)
        if distance < 0.4:
            raise SkillFailure(f"no IK at {distance}")
        return ctx.planners._move(q0, 0.2)

    ctx.planners.arm_look_at = look_at
    views = [LookAt(np.zeros(3), d, 0.5) for d in (0.3, 0.35, 0.45, 0.5)]
    assert run_scene(ArmTo(ctx, views), ctx, clock, 10.0) == Status.SUCCESS
    assert tried == [0.3, 0.35, 0.45]
    tried.clear()
    failing = ArmTo(ctx, views[:2], prefix="cannot look: ")
    assert run_scene(failing, ctx, clock, 10.0) == Status.FAILURE
    assert failing.failure_reason == "cannot look: no IK at 0.3"


def test_arm_to_a_pose_with_no_plan_fails_with_the_move_named():
    ctx, clock, _ = scene_context()
    ctx.planners.arm_reachable = False
    arm = ArmTo(ctx, Pose(np.eye(4), gripper=-1.0), what="pre-grasp")
    assert run_scene(arm, ctx, clock, 5.0) == Status.FAILURE
    assert arm.failure_reason == "pre-grasp: no arm plan found"


def test_pre_empting_arm_to_mid_planning_cancels_the_job_and_holds_the_arm():
    ctx, clock, _ = scene_context()
    ctx.worker = Worker(deterministic=False)
    started, seen_cancel = threading.Event(), threading.Event()

    def arm_to_joints(T_map_base, q0, q_goal, cancel):
        started.set()
        cancel.wait(30.0)
        seen_cancel.set()
        raise Cancelled("arm planning cancelled")

    ctx.planners.arm_to_joints = arm_to_joints
    arm = ArmTo(ctx, Joints([0.0, 0.5, -0.5, 0.0, 0.0, 0.0]))
    arm.tick_once()
    assert started.wait(10.0) and arm.status == Status.RUNNING
    holds = ctx.arm.holds
    arm.stop(Status.INVALID)
    assert seen_cancel.wait(10.0)  # a guard against hanging, not a timing assertion
    assert ctx.arm.holds == holds + 1 and ctx.arm.trajectory is None
    ctx.worker.shutdown()


def test_an_arm_fault_fails_arm_to_mid_motion_and_holds_the_arm():
    ctx, clock, _ = scene_context()
    arm = ArmTo(ctx, Joints([0.5, 1.0, -1.0, 0.0, 0.0, 0.0]))
    run_scene(arm, ctx, clock, 0.3)
    assert ctx.arm.is_moving()
    ctx.arm.fault_reason = "joint 2 encoder"
    assert run_scene(arm, ctx, clock, 1.0) == Status.FAILURE
    assert arm.failure_reason == "arm fault: joint 2 encoder" and not ctx.arm.is_moving()


# -- Look, Gripper, Perceive -------------------------------------------------------------------


def test_look_integrates_its_frames_one_per_tick_after_settling():
    ctx, clock, _ = scene_context()
    look = Look(ctx, camera="wrist", frames=3, settle=0.2)
    assert run_scene(look, ctx, clock, 5.0) == Status.SUCCESS
    assert [f.camera for f in ctx.perception.frames] == ["wrist"] * 3
    assert [f.stamp for f in ctx.perception.frames] == pytest.approx([0.2, 0.3, 0.4])  # settled, one a tick
    ctx.wrist_camera = None
    look = Look(ctx, camera="wrist")
    assert run_scene(look, ctx, clock, 1.0) == Status.FAILURE
    assert look.failure_reason == "no wrist camera on this robot"


def test_look_fails_when_perception_is_unreachable():
    ctx, clock, _ = scene_context()
    ctx.perception.down = True
    look = Look(ctx)
    assert run_scene(look, ctx, clock, 1.0) == Status.FAILURE
    assert look.failure_reason == "perception unreachable: fake service down"
    assert ctx.health.perception_error == "fake service down"


def test_gripper_commands_the_value_and_waits_until_settled():
    ctx, clock, _ = scene_context()
    py_trees.blackboard.Blackboard.set("/test/opening", -0.8)
    grip = Gripper(ctx, Key("/test/opening"), settle=0.5)
    grip.tick_once()
    assert ctx.arm.gripper()[0] == -0.8 and grip.status == Status.RUNNING
    settled = []
    while grip.status == Status.RUNNING:
        clock.advance(0.1)
        settled.append(clock.now())
        grip.tick_once()
    assert grip.status == Status.SUCCESS and settled[-1] == pytest.approx(0.5)


def test_perceive_writes_its_result_or_fails_with_the_callbacks_reason():
    ctx, clock, _ = scene_context()
    ctx.perception.add("mug", cluster_at(1.0, 0.0, 0.8, label="mug"))
    ctx.perception.integrate(ctx.head_camera.capture())  # the fake shows clusters after a frame

    def locate():
        return lambda cancel: ctx.perception.locate("mug")

    find = Perceive(ctx, locate, key="/test/mugs", name="LocateMug")
    assert run_scene(find, ctx, clock, 1.0) == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.get("/test/mugs")[0].label == "mug"

    def none_good(clusters):
        raise SkillFailure(f"{len(clusters)} clusters, none good enough")

    judge = Perceive(ctx, locate, on_result=none_good)
    assert run_scene(judge, ctx, clock, 1.0) == Status.FAILURE
    assert judge.failure_reason == "1 clusters, none good enough"


def test_pre_empting_perceive_cancels_its_job():
    ctx, clock, _ = scene_context()
    ctx.worker = Worker(deterministic=False)
    started = threading.Event()

    def slow():
        def work(cancel):
            started.set()
            cancel.wait(30.0)
            raise Cancelled("query cancelled")

        return work

    find = Perceive(ctx, slow)
    find.tick_once()
    assert started.wait(10.0)
    job = find._job
    find.stop(Status.INVALID)
    assert job.wait(10.0) and job.cancelled and isinstance(job.outcome().error, Cancelled)
    ctx.worker.shutdown()


# -- a skill composed of actions ---------------------------------------------------------------


def test_a_skill_tree_fails_with_its_actions_reason_and_the_log_names_skill_and_action():
    ctx, clock, events = scene_context()
    subtree = py_trees.composites.Sequence(
        "face then grip",
        memory=True,
        children=[TurnTo(ctx, yaw=0.5, name="Face"), ArmTo(ctx, Joints([0, 0, 0.4, 0, 0, 0]), name="Reach")],
    )
    skill = SkillTree("Demo", ctx, subtree, uses_base=True, uses_arm=True)
    assert run_scene(skill, ctx, clock, 20.0) == Status.FAILURE
    reason = skill.failure_reason
    assert reason.startswith("joint goal out of range: joint3 = 0.400 rad")
    assert py_trees.blackboard.Blackboard.get(keys.FAILURE) == {"skill": "Demo", "reason": reason}
    named = [(e, f.get("skill"), f.get("action")) for e, f in events]
    assert ("action_success", "Demo", "Face") in named
    assert ("action_failure", "Demo", "Reach") in named
    assert named[-1] == ("skill_failure", "Demo", None)
    assert [a.name for a in skill.actions()] == ["Face", "Reach"]


def test_a_skill_tree_stops_on_a_fault_of_its_devices_before_ticking_its_actions():
    ctx, clock, _ = scene_context()
    ticks = []
    skill = SkillTree("Waits", ctx, Do("Wait", ctx, lambda: ticks.append(1) or Status.RUNNING), uses_base=True)
    run_scene(skill, ctx, clock, 0.3)
    ctx.health.trigger_estop()
    n = len(ticks)
    assert run_scene(skill, ctx, clock, 1.0) == Status.FAILURE
    assert skill.failure_reason == "emergency stop" and len(ticks) == n and stopped(ctx)


# -- Stand -------------------------------------------------------------------------------------


def test_stand_raises_the_body_and_succeeds_once_the_reported_height_is_there():
    ctx, clock, events = scene_context()
    stand = Stand(ctx, 0.16)
    assert run_scene(stand, ctx, clock, 5.0) == Status.SUCCESS
    assert ctx.base.body_height() == pytest.approx(0.16, abs=0.005)
    assert clock.now() == pytest.approx(0.8, abs=0.15)  # the body rises at 0.2 m/s: it was waited for
    assert any(e == "stand" and f["height"] == 0.16 for e, f in events)


def test_a_body_stopped_by_a_table_top_settles_just_below_it_and_stand_succeeds_there():
    ctx, clock, events = scene_context()
    ctx.base.body_ceiling = 0.05
    stand = Stand(ctx, 0.16)
    assert run_scene(stand, ctx, clock, 5.0) == Status.SUCCESS and stand.blocked
    assert ctx.base.body_height() == pytest.approx(0.04, abs=0.005)  # off the table, not pressing on
    blocked = [f for e, f in events if e == "stance_blocked"]
    assert blocked and blocked[0]["wanted"] == 0.16 and blocked[0]["stopped"] == pytest.approx(0.05, abs=0.003)


def test_a_body_that_does_not_move_at_all_fails_stand_with_both_heights_within_its_timeout():
    ctx, clock, _ = scene_context()
    ctx.base.body_stuck = True
    stand = Stand(ctx, -0.16, timeout=2.0)
    assert run_scene(stand, ctx, clock, 10.0) == Status.FAILURE
    assert "body at +0.000 m" in stand.failure_reason and "commanded +0.010 m" in stand.failure_reason
    assert clock.now() <= 2.3


def test_stance_for_a_cluster_is_that_of_its_centroid():
    high, low = cluster_at(1.0, 0.0, 0.95), cluster_at(1.0, 0.0, 0.35)
    assert stance_for(high) == 0.16 and stance_for(low) == -0.16
    assert stance_for(np.array([1.0, 0.0, 0.62])) == 0.0


def test_stand_rises_only_as_far_as_the_map_leaves_headroom_over_the_body():
    ctx, clock, events = scene_context()
    # a table top 0.105 m over the body's top face (base_link at z 0 here), over its nose
    xs, ys = np.meshgrid(np.arange(0.3, 0.55, 0.02), np.arange(-0.3, 0.31, 0.02))
    ctx.perception.obstacles = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.12 + 0.105)], axis=1)
    stand = Stand(ctx, 0.16)
    assert run_scene(stand, ctx, clock, 5.0) == Status.SUCCESS and not stand.blocked
    assert ctx.base.body_height() == pytest.approx(0.06, abs=0.005)  # 4.5 cm under the top
    limited = [f for e, f in events if e == "stance_limited"]
    assert limited == [{**limited[0], "wanted": 0.16, "height": 0.06}]


def test_headroom_never_limits_a_body_that_sinks_and_a_clear_map_leaves_the_height_wanted():
    ctx, _, _ = scene_context()
    T = ctx.T_map_base()
    assert headroom(ctx.perception, T, 0.0, -0.16) == -0.16
    assert headroom(ctx.perception, T, 0.0, 0.16) == pytest.approx(0.16)


def test_a_receptacle_edge_beside_the_nose_does_not_keep_the_body_down():
    ctx, _, _ = scene_context()
    # a cart's top edge 3.5 cm ahead of the nose, at the height of the raised top face
    ys = np.arange(-0.4, 0.41, 0.02)
    ctx.perception.obstacles = np.stack([np.full(ys.size, 0.535), ys, np.full(ys.size, 0.12 + 0.06)], axis=1)
    assert headroom(ctx.perception, ctx.T_map_base(), 0.0, 0.16) == pytest.approx(0.16)
