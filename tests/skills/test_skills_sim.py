"""The skills on the simulated robot: real drivers over in-memory transports to the controller
stand-ins, MuJoCo physics, ray-cast cameras and the perception service (the `geff` plugin's
`geff_robot`). Success and stopping are checked from simulator and driver state."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from skills_sim_steps import AT_THE_WORKBENCH, screwdriver_grasp_planned

from skills import keys
from skills.explore import Explore
from skills.grasp import OpenPushCloseGrasp
from skills.guards import guarded
from skills.navigate_to import NavigateTo
from skills.search_object import SearchObject
from skills.wrist_multiview import WristMultiview

NEAR_LAB_TABLE = pytest.mark.geff_start(2.8, 2.7, 90)  # 1.1 m in front of the lab table
CYCLE = 0.002  # the drivers' control period, s


def bb(key):
    return py_trees.blackboard.Blackboard.get(key) if py_trees.blackboard.Blackboard.exists(key) else None


def sent_velocity(robot) -> tuple[float, float, float]:
    """The velocity in the HighCmd frame the B1 driver sent in its latest cycle."""
    cmd = robot.harness.base.last_command
    return (cmd.velocity[0], cmd.velocity[1], cmd.yaw_speed)


def yaw_rate(robot) -> float:
    state = robot.harness.base.state
    return 0.0 if state is None else state.wz


@NEAR_LAB_TABLE
def test_search_object_finds_the_ball_on_the_table(geff_robot, tick_until):
    search = SearchObject(geff_robot.ctx, "tennis ball", within="lab table", approach=False)
    assert tick_until(search, geff_robot, timeout=20.0) == Status.SUCCESS
    found = bb(keys.OBJECT_CLUSTER).centroid
    truth = geff_robot.truth.object_pose("tennis_ball")[:3, 3]
    assert np.linalg.norm(found - truth) < 0.1


@NEAR_LAB_TABLE
def test_search_object_looks_around_then_fails_when_the_object_is_not_there(geff_robot, tick_until):
    search = SearchObject(geff_robot.ctx, "teddy bear", within="lab table", raise_camera=False)
    assert tick_until(search, geff_robot, timeout=40.0) == Status.FAILURE
    assert search.failure_reason.startswith("object not found: 'teddy bear' on/near 'lab table'")
    assert search.looked_from == ["turn +0.60", "turn -0.60"]  # from the direction facing the table
    x, y, yaw = geff_robot.truth.base_pose()
    table = _receptacle_xy(geff_robot, "lab_table")  # the turns are measured from facing the table
    assert math.remainder(yaw - math.atan2(table[1] - y, table[0] - x), math.tau) == pytest.approx(-0.6, abs=0.2)
    assert sent_velocity(geff_robot) == (0.0, 0.0, 0.0)


def _turning(robot, tick_until, skill):
    """Tick until the base is visibly turning."""
    tick_until(skill, robot, timeout=10.0, until=lambda r: abs(yaw_rate(r)) > 0.2)
    assert skill.status == Status.RUNNING and abs(yaw_rate(robot)) > 0.2


@NEAR_LAB_TABLE
def test_preemption_mid_motion_stops_the_base_within_one_control_cycle(geff_robot, tick_until):
    search = SearchObject(geff_robot.ctx, "teddy bear", within="lab table", raise_camera=False)
    _turning(geff_robot, tick_until, search)
    assert sent_velocity(geff_robot) != (0.0, 0.0, 0.0)
    search.stop(Status.INVALID)
    geff_robot.step(CYCLE)
    assert sent_velocity(geff_robot) == (0.0, 0.0, 0.0)


@NEAR_LAB_TABLE
def test_driver_fault_mid_skill_fails_with_the_fault_and_the_base_is_stopped(geff_robot, geff_faults, tick_until):
    search = SearchObject(geff_robot.ctx, "teddy bear", within="lab table", raise_camera=False)
    _turning(geff_robot, tick_until, search)
    geff_faults.base_state_stale()
    assert tick_until(search, geff_robot, timeout=2.0) == Status.FAILURE
    assert search.failure_reason.startswith("base fault: ") and "state_timeout" in search.failure_reason
    assert sent_velocity(geff_robot) == (0.0, 0.0, 0.0)


@NEAR_LAB_TABLE
@pytest.mark.parametrize(
    "fault, reason", [("estop", "emergency stop"), ("battery", "battery low"), ("perception", "perception unreachable")]
)
def test_guard_stops_a_turning_robot_within_one_control_cycle(geff_robot, geff_faults, tick_until, fault, reason):
    search = SearchObject(geff_robot.ctx, "teddy bear", within="lab table", raise_camera=False)
    tree = guarded(search, geff_robot.ctx)
    _turning(geff_robot, tick_until, tree)
    if fault == "estop":
        geff_faults.estop()
    elif fault == "battery":
        geff_faults.battery(5)
        geff_robot.step(0.01)  # the next state frames carry the new charge
    else:
        geff_faults.perception_down()
        # the skill finds the service gone at its next perception call, after this turn
        assert tick_until(tree, geff_robot, timeout=10.0) == Status.FAILURE
        assert geff_robot.ctx.health.perception_error
    tree.tick_once()
    assert tree.status == Status.FAILURE
    assert bb(keys.FAILURE)["reason"].startswith(reason)
    geff_robot.step(CYCLE)
    assert sent_velocity(geff_robot) == (0.0, 0.0, 0.0)


IN_FRONT_OF_BALL = pytest.mark.geff_start(3.2, 3.0, 90)  # the tennis ball 0.8 m ahead, on the table


def _find_ball(robot, tick_until):
    search = SearchObject(robot.ctx, "tennis ball", within="lab table", raise_camera=False, approach=False)
    assert tick_until(search, robot, timeout=20.0) == Status.SUCCESS


def sent_joint_velocities(robot) -> list[float]:
    """The joint velocities in the SendCmd frame the Z1 driver sent in its latest cycle."""
    return [j.w for j in robot.harness.arm.last_command.payload.joints[:6]]


@IN_FRONT_OF_BALL
def test_wrist_multiview_streams_the_arm_to_each_view_and_integrates_wrist_frames(geff_robot, tick_until):
    _find_ball(geff_robot, tick_until)
    view = WristMultiview(geff_robot.ctx, views=3)
    assert tick_until(view, geff_robot, timeout=30.0) == Status.SUCCESS
    assert bb(keys.VIEWS_DONE) == 3 and not view.skipped
    follows = [f for e, f in geff_robot.events if e == "arm_follow"]
    assert len(follows) == 3
    # the wrist camera ended up close to the ball and looking at it
    tcp = geff_robot.truth.tcp_pose()
    ball = geff_robot.truth.object_pose("tennis_ball")[:3, 3]
    to_ball = ball - tcp[:3, 3]
    assert 0.15 < np.linalg.norm(to_ball) < 0.4
    assert np.dot(tcp[:3, 0], to_ball / np.linalg.norm(to_ball)) > 0.9
    assert not geff_robot.harness.arm.following


@IN_FRONT_OF_BALL
def test_preemption_mid_arm_motion_holds_the_arm_within_one_control_cycle(geff_robot, tick_until):
    _find_ball(geff_robot, tick_until)
    view = WristMultiview(geff_robot.ctx, views=3)
    tick_until(view, geff_robot, timeout=10.0, until=lambda r: np.max(np.abs(r.harness.arm.state.dq)) > 0.2)
    assert geff_robot.harness.arm.following
    assert max(abs(w) for w in sent_joint_velocities(geff_robot)) > 0.05
    view.stop(Status.INVALID)
    geff_robot.step(CYCLE)
    assert not geff_robot.harness.arm.following
    assert sent_joint_velocities(geff_robot) == [0.0] * 6
    q_stop = geff_robot.harness.arm.state.q.copy()
    geff_robot.step(0.5)
    state = geff_robot.harness.arm.state
    assert np.max(np.abs(state.dq)) < 0.02  # at rest, near where it was stopped
    assert np.max(np.abs(state.q - q_stop)) < 0.1


@IN_FRONT_OF_BALL
def test_arm_motor_error_mid_view_fails_with_the_fault(geff_robot, geff_faults, tick_until):
    _find_ball(geff_robot, tick_until)
    view = WristMultiview(geff_robot.ctx, views=3)
    tick_until(view, geff_robot, timeout=10.0, until=lambda r: r.harness.arm.following)
    geff_faults.arm_motor_error(joint=2, bits=1)
    assert tick_until(view, geff_robot, timeout=2.0) == Status.FAILURE
    assert view.failure_reason.startswith("arm fault: ") and "motor_error" in view.failure_reason
    assert not geff_robot.harness.arm.following


def _receptacle_xy(robot, name: str) -> np.ndarray:
    spec = next(r for r in robot.harness.world.spec.receptacles if r.name == name)
    return np.array(spec.pose[:2], dtype=float)


def test_navigate_to_arrives_at_a_standoff_facing_the_table(geff_robot, tick_until):
    nav = NavigateTo(geff_robot.ctx, "lab table")
    assert tick_until(nav, geff_robot, timeout=60.0) == Status.SUCCESS
    x, y, yaw = geff_robot.truth.base_pose()
    goal = bb(keys.BASE_GOAL)
    assert np.hypot(x - goal[0, 3], y - goal[1, 3]) <= geff_robot.ctx.config.goal_tolerance_xy
    table = _receptacle_xy(geff_robot, "lab_table")
    assert abs(math.remainder(math.atan2(table[1] - y, table[0] - x) - yaw, math.tau)) < 0.6  # faces the table
    assert (
        abs(math.remainder(math.atan2(nav.face_xy[1] - y, nav.face_xy[0] - x) - yaw, math.tau))
        <= geff_robot.ctx.config.goal_tolerance_yaw
    )
    # the part seen of the 1.4 x 0.7 m table: its centroid lies on the table's top
    spec = next(r for r in geff_robot.harness.world.spec.receptacles if r.name == "lab_table")
    dx, dy = np.abs(bb(keys.RECEPTACLE_CLUSTER).centroid[:2] - table)
    assert spec.pose[2] == 0 and dx <= spec.size[0] / 2 and dy <= spec.size[1] / 2
    assert "lab_table" not in geff_robot.truth.collided_with("base")
    geff_robot.step(0.5)
    assert abs(geff_robot.harness.base.state.vx) < 0.02 and abs(geff_robot.harness.base.state.wz) < 0.02


def test_navigate_to_fails_without_moving_when_the_target_is_nowhere(geff_robot, tick_until):
    nav = NavigateTo(geff_robot.ctx, "fire truck")
    assert tick_until(nav, geff_robot, timeout=10.0) == Status.FAILURE
    assert nav.failure_reason == "target not found: 'fire truck'"
    assert geff_robot.truth.base_pose()[:2] == pytest.approx((1.2, 1.2), abs=0.02)


def test_navigate_to_keeps_clear_of_a_person_walking_into_the_room(geff_robot, tick_until):
    geff_robot.step(9.0)  # the visitor has come through the door and walks across the lab
    closest = []

    def watch(robot) -> bool:
        x, y, _ = robot.truth.base_pose()
        px, py = robot.truth.people()["visitor"]
        closest.append(math.hypot(px - x, py - y))
        return False

    nav = NavigateTo(geff_robot.ctx, "workbench")
    assert tick_until(nav, geff_robot, timeout=60.0, until=watch) == Status.SUCCESS
    assert "visitor" not in geff_robot.truth.collided_with("base")
    assert min(closest) > 0.6


def test_explore_looks_round_before_driving_and_sees_the_shelf(geff_robot, tick_until):
    explore = Explore(geff_robot.ctx, until=["shelf"], timeout=60.0)
    assert tick_until(explore, geff_robot, timeout=60.0) == Status.SUCCESS
    names = geff_robot.event_names()
    assert "explore_spin" in names
    assert "frontier" not in names  # seen while turning: no drive needed
    seen = bb(keys.SEEN_TARGETS)["shelf"]
    assert np.linalg.norm(seen.centroid[:2] - _receptacle_xy(geff_robot, "lab_shelf")) < 0.5
    geff_robot.step(CYCLE)
    assert sent_velocity(geff_robot) == (0.0, 0.0, 0.0)


def test_explore_fails_on_its_time_budget(geff_robot, tick_until):
    explore = Explore(geff_robot.ctx, until=["fire truck"], timeout=3.0)
    assert tick_until(explore, geff_robot, timeout=10.0) == Status.FAILURE
    assert explore.failure_reason.startswith("explore timed out after 3 s")
    assert geff_robot.clock.now() < 4.0


@AT_THE_WORKBENCH
def test_part_query_then_open_push_close_lifts_the_screwdriver_by_its_grip(geff_robot, tick_until):
    screwdriver_grasp_planned(geff_robot, tick_until)
    grip = bb(keys.PART_CLUSTER).centroid
    truth = geff_robot.truth.object_pose("screwdriver")[:3, 3]
    assert np.linalg.norm(grip - truth) < 0.12  # on the tool (the grip is one end of it)
    z0 = truth[2]
    grasp = OpenPushCloseGrasp(geff_robot.ctx)
    assert tick_until(grasp, geff_robot, timeout=30.0) == Status.SUCCESS
    held = geff_robot.truth.held()
    assert held is not None and held.instance == "screwdriver" and "grip" in held.parts
    assert geff_robot.truth.object_pose("screwdriver")[2, 3] > z0 + 0.02  # lifted off the bench
    assert bb(keys.GRASP_HELD) is True


@AT_THE_WORKBENCH
def test_a_grasp_that_closes_on_nothing_fails_as_slipped(geff_robot, tick_until):
    screwdriver_grasp_planned(geff_robot, tick_until)
    plan = bb(keys.GRASP_PLAN)
    shift = np.eye(4)
    shift[1, 3] = 0.09  # the whole grasp 9 cm to the side of the tool: the jaws close on air
    py_trees.blackboard.Blackboard.set(
        keys.GRASP_PLAN,
        dataclasses.replace(
            plan,
            T_map_pregrasp=shift @ plan.T_map_pregrasp,
            T_map_grasp=shift @ plan.T_map_grasp,
            T_map_lift=shift @ plan.T_map_lift,
        ),
    )
    grasp = OpenPushCloseGrasp(geff_robot.ctx)
    assert tick_until(grasp, geff_robot, timeout=30.0) == Status.FAILURE
    assert grasp.failure_reason.startswith("grasp slipped after closing")
    assert geff_robot.truth.held() is None and bb(keys.GRASP_HELD) is False


def test_a_skill_run_twice_with_one_seed_logs_the_same_events():
    from executive.testing import build_mock_robot, tick_until

    logs = []
    for _ in range(2):
        py_trees.blackboard.Blackboard.clear()
        robot = build_mock_robot("lab", seed=3, start=(2.8, 2.7, 90))
        search = SearchObject(robot.ctx, "teddy bear", within="lab table", raise_camera=False)
        assert tick_until(search, robot, timeout=30.0) == Status.FAILURE
        logs.append((robot.events, robot.harness.state_digest()))
        robot.harness.close()
    assert logs[0][0] == logs[1][0]
    assert logs[0][1] == logs[1][1]
    py_trees.blackboard.Blackboard.clear()


@pytest.mark.geff_start(1.5, 2.5, 180)  # facing the west wall: nothing free is known yet
def test_explore_facing_a_wall_turns_around_first_and_finds_the_workbench(geff_robot, tick_until):
    explore = Explore(geff_robot.ctx, until=["workbench"], timeout=30.0)
    assert tick_until(explore, geff_robot, timeout=30.0) == Status.SUCCESS
    assert "explore_spin" in geff_robot.event_names()
    seen = bb(keys.SEEN_TARGETS)["workbench"]
    assert np.linalg.norm(seen.centroid[:2] - _receptacle_xy(geff_robot, "workbench")) < 0.6
