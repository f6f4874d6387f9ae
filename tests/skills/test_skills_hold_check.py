"""Checking what the gripper holds (skills/hold_check.py, skills/grasp.py): the jaws' gap against
the part's measured width, and the wrist camera's look near the jaws after the lift. A real hold
passes both; the gripper reading "held" at a width far off the plan's, or jaws with nothing near
them, fail the grasp with the figures."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from py_trees.common import Status
from scipy.spatial.transform import Rotation
from skills_fakes import HELD_BAR, T_TCP_WRIST, box_surface, cluster_at, run_scene, scene_context, splat_frame
from skills_sim_steps import AT_THE_WORKBENCH, screwdriver_grasp_planned

from drivers import z1_model
from motion.grasp import z1_jaws
from skills import keys
from skills.grasp import OpenPushCloseGrasp
from skills.hold_check import (
    MIN_VIEW_AREA,
    NARROWER_TOLERANCE,
    WIDER_TOLERANCE,
    jaw_gaps,
    jaws_view,
    mover_pose,
    risen_support_z,
    support_below_tcp,
    support_depth,
    width_between_fingers,
    width_disagreement,
)
from skills.part_query import PartQuery

JAWS = z1_jaws()
OPEN_ANGLES = st.floats(min_value=-0.8, max_value=-0.02)  # the moving jaw still covers the TCP


def bb(key):
    return py_trees.blackboard.Blackboard.get(key) if py_trees.blackboard.Blackboard.exists(key) else None


# -- the jaws' gaps ------------------------------------------------------------------------------


def test_the_moving_jaws_pose_is_the_one_the_grasp_geometry_uses():
    for angle in (0.0, -0.3, -1.0):
        T = mover_pose(JAWS, angle)
        half = JAWS.mover_box[1]
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        corners = (signs * half) @ T[:3, :3].T + T[:3, 3]
        assert np.allclose(corners, JAWS.corners(angle)[-8:])


@given(OPEN_ANGLES)
@settings(max_examples=60, deadline=None)
def test_the_jaws_open_in_a_v_narrowest_at_the_palm_and_the_tcp_gap_is_the_grasp_geometrys(angle):
    gaps = jaw_gaps(JAWS, angle)
    assert gaps.palm < gaps.tcp < gaps.tip
    assert gaps.tcp == pytest.approx(JAWS.gap_at_tcp(angle), abs=1e-9)


def test_closed_jaws_are_parallel():
    gaps = jaw_gaps(JAWS, z1_model.GRIPPER_UPPER)
    assert gaps.palm == pytest.approx(gaps.tip, abs=1e-9) == pytest.approx(JAWS.gap_at_tcp(0.0))


@given(st.floats(min_value=0.014, max_value=0.045))
@settings(max_examples=60, deadline=None)
def test_a_part_held_at_its_measured_width_between_the_tcp_and_the_tips_agrees(width):
    for station in ("tcp", "tip"):
        # the opening at which the gap at that station is the part's width
        angles = np.linspace(-0.8, 0.0, 801)
        gap_there = np.array([getattr(jaw_gaps(JAWS, a), station) for a in angles])
        if not gap_there.min() <= width <= gap_there.max():
            continue
        angle = angles[np.argmin(np.abs(gap_there - width))]
        assert width_disagreement(jaw_gaps(JAWS, angle), width) is None, (station, angle)


@given(OPEN_ANGLES, st.floats(min_value=0.0, max_value=0.07))
@settings(max_examples=100, deadline=None)
def test_width_agreement_is_the_tips_not_too_narrow_and_the_tcp_not_too_wide(angle, width):
    gaps = jaw_gaps(JAWS, angle)
    why = width_disagreement(gaps, width)
    fits = gaps.tip >= width - NARROWER_TOLERANCE and gaps.tcp <= width + WIDER_TOLERANCE
    assert (why is None) == fits
    if gaps.tip < width - NARROWER_TOLERANCE:
        assert why is not None and why.startswith("narrower")
    elif not fits:
        assert why is not None and "something else is between them" in why


@given(OPEN_ANGLES, st.floats(min_value=0.0, max_value=0.07), st.floats(min_value=0.0, max_value=0.03))
@settings(max_examples=100, deadline=None)
def test_jaws_that_fit_either_measure_of_the_part_fit_the_two_together(angle, least, extra):
    gaps = jaw_gaps(JAWS, angle)
    if width_disagreement(gaps, least) is None or width_disagreement(gaps, least + extra) is None:
        assert width_disagreement(gaps, least, least + extra) is None


def test_nearly_closed_jaws_disagree_with_a_28_mm_part_and_jaws_40_mm_apart_with_a_15_mm_part():
    assert width_disagreement(jaw_gaps(JAWS, -0.02), 0.028).startswith("narrower than it by more than 12 mm")
    assert "something else is between them" in width_disagreement(jaw_gaps(JAWS, -0.5), 0.015)


# -- the wrist look near the jaws ----------------------------------------------------------------


def _pose(rotvec, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def _frame_of(local_boxes, T_map_tcp, background: float = 1.5):
    """The wrist frame of boxes given in the TCP frame, the camera at its mount on the jaws."""
    points = [box_surface(c, h) @ T_map_tcp[:3, :3].T + T_map_tcp[:3, 3] for c, h in local_boxes]
    pts = np.vstack(points) if points else np.zeros((0, 3))
    return splat_frame(pts, T_map_tcp @ T_TCP_WRIST, background=background)


ANGLE = -0.15  # jaws closed on an 18 mm bar (gap at the TCP)
ROTATIONS = st.tuples(*[st.floats(min_value=-math.pi, max_value=math.pi)] * 3).map(np.array)


@given(ROTATIONS, st.tuples(*[st.floats(min_value=-3.0, max_value=3.0)] * 3).map(np.array))
@settings(max_examples=25, deadline=None)
def test_a_part_sticking_out_of_the_jaws_is_seen_near_them_wherever_the_gripper_is(rotvec, t):
    T_map_tcp = _pose(rotvec, t)
    view = jaws_view(_frame_of([HELD_BAR], T_map_tcp), T_map_tcp, JAWS, ANGLE, min_z=-np.inf)
    assert view.area >= MIN_VIEW_AREA and view.points > 0
    assert view.hidden > 0  # between the fingers the fixed jaw hides it from the camera


def test_nothing_near_the_jaws_is_nothing_held():
    T_map_tcp = _pose([0.0, 0.4, 0.0], [1.0, 0.0, 1.0])
    view = jaws_view(_frame_of([], T_map_tcp), T_map_tcp, JAWS, ANGLE, min_z=-np.inf)
    assert view.points == 0 and view.area == 0.0


def test_a_part_wholly_between_the_fingers_cannot_be_seen_behind_the_fixed_jaw():
    inside = ((0.0, 0.0, 0.005), (0.02, 0.012, 0.008))  # within the fingers' length and width
    T_map_tcp = _pose([0.0, 0.0, 0.0], [0.5, 0.0, 1.0])
    view = jaws_view(_frame_of([inside], T_map_tcp), T_map_tcp, JAWS, ANGLE, min_z=-np.inf)
    # nearer than 7 cm to the camera (most of the fingers) it gives no depth; the rest is hidden
    assert view.points == 0 and view.hidden > 0


def test_what_lies_lower_than_the_support_would_have_risen_to_does_not_count():
    # jaws pointing down (a top-down grasp) with the TCP at 1 m; the support was 4 cm below the
    # TCP when they closed, so had it come up with them it would be at 0.96 m now (less 1 cm)
    T_map_tcp = _pose([0.0, math.pi / 2, 0.0], [1.0, 0.0, 1.0])
    min_z = risen_support_z(1.0, 0.04)
    assert min_z == pytest.approx(0.95)
    held = jaws_view(_frame_of([HELD_BAR], T_map_tcp), T_map_tcp, JAWS, ANGLE, min_z)
    assert held.area >= MIN_VIEW_AREA  # the bar in the jaws is at 0.97-1.0 m
    top = np.array([1.0, 0.0, 0.944])  # a table top 5.6 cm below the TCP, 2.6 cm past the tips
    frame = splat_frame(box_surface(top, (0.1, 0.1, 0.001), step=0.001), T_map_tcp @ T_TCP_WRIST, background=1.5)
    anywhere = jaws_view(frame, T_map_tcp, JAWS, ANGLE, min_z=-np.inf)
    assert anywhere.area >= MIN_VIEW_AREA  # near the jaws, but ...
    lower = jaws_view(frame, T_map_tcp, JAWS, ANGLE, min_z)
    assert lower.points == 0 and lower.low == anywhere.points  # ... lower than a lifted thing could be


def test_a_tall_thing_lifted_by_its_top_counts_where_it_hangs_below_the_jaws():
    # A bottle gripped from above by its neck, 10 cm above the shelf; lifted 10 cm. Its shoulder
    # hangs 5-7 cm below the TCP: below where the jaws' bound puts the support, above where the
    # support that the plan found would be now.
    T_grasp = _pose([0.0, math.pi / 2, 0.0], [1.0, 0.0, 0.9])
    T_lifted = _pose([0.0, math.pi / 2, 0.0], [1.0, 0.0, 1.0])
    shoulder = ((0.06, 0.0, 0.006), (0.01, 0.03, 0.032))  # TCP frame: x down, past the tips
    frame = _frame_of([shoulder], T_lifted)
    bound = support_depth(JAWS, T_grasp, -1.2, None)
    assert bound == pytest.approx(support_below_tcp(JAWS, T_grasp, -1.2))
    guessed = jaws_view(frame, T_lifted, JAWS, ANGLE, risen_support_z(1.0, bound))
    assert guessed.area < MIN_VIEW_AREA and guessed.low > 0  # "still on the support"
    found = support_depth(JAWS, T_grasp, -1.2, 0.8)
    assert found == pytest.approx(0.1)
    held = jaws_view(frame, T_lifted, JAWS, ANGLE, risen_support_z(1.0, found))
    assert held.area >= MIN_VIEW_AREA
    assert support_depth(JAWS, T_grasp, -1.2, 0.89) == pytest.approx(bound)  # never nearer than the bound


def test_the_support_is_at_least_as_far_below_the_tcp_as_the_open_jaws_reach():
    T_down = _pose([0.0, math.pi / 2, 0.0], [1.0, 0.0, 1.0])
    lowest_tip = -max(c @ [1.0, 0.0, 0.0] for c in JAWS.corners(-1.2))  # TCP x points down
    assert support_below_tcp(JAWS, T_down, -1.2) == pytest.approx(-lowest_tip + 0.005)
    assert 0.03 < support_below_tcp(JAWS, T_down, -1.2) < 0.1


# -- the grasp skill with the checks (in-process doubles) ---------------------------------------


def _grasp_ready(ctx, object_q: float | None = -0.15):  # 20 mm at the TCP, as planned
    set_bb = py_trees.blackboard.Blackboard.set
    set_bb(keys.OBJECT_CLUSTER, cluster_at(1.0, 0.0, 0.85, size=0.1, label="mug"))
    ctx.perception.parts["handle"] = cluster_at(1.05, 0.05, 0.85, size=0.02)
    query = PartQuery(ctx, "handle")
    query.tick_once()
    assert query.status == Status.SUCCESS
    ctx.arm.object_q = object_q


def test_a_hold_the_gripper_and_the_wrist_camera_agree_on_succeeds_and_logs_the_figures():
    py_trees.blackboard.Blackboard.clear()
    ctx, clock, events = scene_context()
    _grasp_ready(ctx)
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.SUCCESS
    assert bb(keys.GRASP_HELD) is True
    checks = [f for e, f in events if e == "grasp_check"]
    assert [c["when"] for c in checks] == ["after closing", "after lift"]
    assert all(c["part_mm"] == 20.0 and c["gap_palm_mm"] < c["gap_tcp_mm"] < c["gap_tip_mm"] for c in checks)
    (look,) = [f for e, f in events if e == "grasp_look"]
    assert look["area_mm2"] >= look["min_area_mm2"] and look["points"] > 0


def test_the_gripper_reading_held_at_a_width_far_off_the_plans_fails_the_grasp():
    py_trees.blackboard.Blackboard.clear()
    ctx, clock, events = scene_context()
    _grasp_ready(ctx, object_q=-0.03)  # the jaws stop 14 mm apart, with load
    plan = bb(keys.GRASP_PLAN)
    py_trees.blackboard.Blackboard.set(keys.GRASP_PLAN, dataclasses.replace(plan, part_thickness=0.04))
    py_trees.blackboard.Blackboard.set(keys.PART_CLUSTER, None)  # no points: the plan's width decides
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.FAILURE
    assert grasp.failure_reason.startswith(
        "grasp check after closing: jaws at 14 mm (12 at the palm to 14 at the tips)"
    )
    assert "the part measured 40 mm: narrower than it by more than 12 mm" in grasp.failure_reason
    assert bb(keys.GRASP_HELD) is False
    assert not [e for e, _ in events if e == "grasp_look"]  # it never got to lift


def test_jaws_held_open_far_wider_than_the_part_fail_the_grasp_as_something_else_between_them():
    py_trees.blackboard.Blackboard.clear()
    ctx, clock, events = scene_context()
    _grasp_ready(ctx, object_q=-0.5)  # 41 mm at the TCP; the plan's part is 20 mm, 2 cm of points
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.FAILURE
    (check,) = [f for e, f in events if e == "grasp_check"]
    assert check["part_mm"] == 20.0 and 15.0 < check["between_fingers_mm"] < 21.0
    assert grasp.failure_reason.startswith("grasp check after closing: jaws at 41 mm")
    assert "the part measured 20 mm across it, " in grasp.failure_reason
    assert grasp.failure_reason.endswith("wider than it by more than 10 mm at the TCP: something else is between them")


def test_a_handle_held_at_its_bar_agrees_though_the_plan_measured_it_across_its_arms():
    py_trees.blackboard.Blackboard.clear()
    ctx, clock, events = scene_context()
    _grasp_ready(ctx, object_q=-0.06)  # 15 mm at the TCP, 17 at the tips: the bar
    plan = bb(keys.GRASP_PLAN)
    py_trees.blackboard.Blackboard.set(keys.GRASP_PLAN, dataclasses.replace(plan, part_thickness=0.031))
    assert run_scene(OpenPushCloseGrasp(ctx), ctx, clock, 30.0) == Status.SUCCESS
    # without the points between the fingers, the plan's 31 mm alone would have refused it
    assert width_disagreement(jaw_gaps(JAWS, -0.06), 0.031) is not None


def test_a_part_width_is_measured_from_its_points_between_the_fingers_only():
    T = _pose([0.0, 0.0, 0.0], [1.0, 0.0, 1.0])
    bar = box_surface((0.0, 0.0, 0.002), (0.006, 0.03, 0.008), step=0.002)  # 16 mm across the jaws
    arms = box_surface((0.0, 0.027, 0.02), (0.005, 0.003, 0.016), step=0.002)  # wider, beside the fingers
    pts = np.vstack([bar, arms, [[0.5, 0.0, 0.0]]]) + T[:3, 3]
    width = width_between_fingers(pts, T, JAWS, floor_z=0.0)
    assert width == pytest.approx(0.016, abs=0.002)
    assert width_between_fingers(pts[:5], T, JAWS, floor_z=0.0) is None  # too few to tell
    below = width_between_fingers(pts, T, JAWS, floor_z=1.0 + 0.004)  # the lower half is the support's
    assert below < 0.008


def test_jaws_the_gripper_calls_held_with_nothing_near_them_fail_the_grasp():
    py_trees.blackboard.Blackboard.clear()
    ctx, clock, events = scene_context()
    _grasp_ready(ctx)
    ctx.wrist_camera.shows_part = False  # the gripper reads load, the camera sees nothing
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.FAILURE
    assert grasp.failure_reason.startswith("grasp check after lift: the wrist camera sees 0 mm^2 near the jaws")
    assert "nothing came up with them" in grasp.failure_reason
    assert bb(keys.GRASP_HELD) is False


def test_without_a_wrist_camera_the_grasp_cannot_be_confirmed():
    py_trees.blackboard.Blackboard.clear()
    ctx, clock, _ = scene_context()
    _grasp_ready(ctx)
    ctx.wrist_camera = None
    grasp = OpenPushCloseGrasp(ctx)
    assert run_scene(grasp, ctx, clock, 30.0) == Status.FAILURE
    assert grasp.failure_reason == "grasp check after lift: no wrist camera to look at the jaws"


# -- on the simulated robot ----------------------------------------------------------------------


@AT_THE_WORKBENCH
def test_a_real_grasp_of_the_screwdriver_passes_the_width_check_and_the_wrist_look(geff_robot, tick_until):
    screwdriver_grasp_planned(geff_robot, tick_until)
    grasp = OpenPushCloseGrasp(geff_robot.ctx)
    assert tick_until(grasp, geff_robot, timeout=30.0) == Status.SUCCESS, grasp.failure_reason
    held = geff_robot.truth.held()
    assert held is not None and held.instance == "screwdriver"
    checks = [f for e, f in geff_robot.events if e == "grasp_check"]
    assert [c["when"] for c in checks] == ["after closing", "after lift"]
    for c in checks:  # the 28 mm grip: measured within a few mm, held near the finger tips
        assert c["gap_tip_mm"] >= c["part_mm"] - NARROWER_TOLERANCE * 1000
        assert c["gap_tcp_mm"] <= c["part_mm"] + WIDER_TOLERANCE * 1000
    (look,) = [f for e, f in geff_robot.events if e == "grasp_look"]
    assert look["area_mm2"] >= look["min_area_mm2"]
    assert look["hidden"] > 0  # the simulated camera sees through the fixed jaw; those do not count
    assert bb(keys.GRASP_HELD) is True


class _WithoutObject:
    """The wrist camera with one object's pixels read as no return (as if it were not there)."""

    def __init__(self, camera, label: str) -> None:
        self.camera, self.label = camera, label
        self.name, self.intrinsics = camera.name, camera.intrinsics

    def capture(self):
        frame = self.camera.capture()
        ids = [i for i, (obj, _) in frame.segmentation.labels.items() if obj == self.label]
        depth = np.where(np.isin(frame.segmentation.ids, ids), 0.0, frame.depth).astype(np.float32)
        return dataclasses.replace(frame, depth=depth)


@AT_THE_WORKBENCH
def test_frames_with_nothing_near_the_jaws_fail_the_grasp(geff_robot, tick_until):
    screwdriver_grasp_planned(geff_robot, tick_until)
    ctx = geff_robot.ctx
    ctx.wrist_camera = _WithoutObject(ctx.wrist_camera, "screwdriver")
    ctx.head_camera = _WithoutObject(ctx.head_camera, "screwdriver")
    grasp = OpenPushCloseGrasp(ctx)
    assert tick_until(grasp, geff_robot, timeout=30.0) == Status.FAILURE
    assert grasp.failure_reason.startswith("grasp check after lift: the wrist camera sees 0 mm^2 near the jaws")
    assert "and the head camera 0 pixels (needs 5): nothing came up with them" in grasp.failure_reason
    assert [f["when"] for e, f in geff_robot.events if e == "grasp_check"] == ["after closing", "after lift"]
    assert bb(keys.GRASP_HELD) is False


@AT_THE_WORKBENCH
def test_the_head_camera_confirms_a_held_tool_the_wrist_camera_cannot_see(geff_robot, tick_until):
    """The second witness: a part held where the wrist camera sees too little of it (blinded
    here) is confirmed by the head camera's pixels near the lifted jaws."""
    screwdriver_grasp_planned(geff_robot, tick_until)
    geff_robot.ctx.wrist_camera = _WithoutObject(geff_robot.ctx.wrist_camera, "screwdriver")
    grasp = OpenPushCloseGrasp(geff_robot.ctx)
    assert tick_until(grasp, geff_robot, timeout=30.0) == Status.SUCCESS, grasp.failure_reason
    (look,) = [f for e, f in geff_robot.events if e == "grasp_look"]
    assert look["area_mm2"] < look["min_area_mm2"] and look["head_points"] >= look["head_min_points"]
    held = geff_robot.truth.held()
    assert held is not None and held.instance == "screwdriver" and bb(keys.GRASP_HELD) is True
