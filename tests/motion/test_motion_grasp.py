"""Open-push-close grasp geometry from part and object points."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.transforms import is_rigid
from motion.grasp import (
    PINCH_TILT,
    GraspError,
    approach_direction,
    gripper_angle_for_gap,
    linear_joint_path,
    max_jaw_gap,
    plan_grasp,
    span,
    z1_jaws,
)
from motion.z1_kinematics import Z1Kinematics


def _in_tcp(plan, points: np.ndarray) -> np.ndarray:
    T = plan.T_map_grasp
    return (points - T[:3, 3]) @ T[:3, :3]


def _lowest_gripper_point(plan) -> float:
    """Lowest map z of any gripper box (housing, jaws) at the grasp, the gripper open and closed
    onto the part."""
    T = plan.T_map_grasp
    jaws = z1_jaws()
    corners = np.vstack([jaws.corners(plan.gripper_open), jaws.corners(jaws.angle_for_gap(plan.part_thickness))])
    return float(np.min((corners @ T[:3, :3].T + T[:3, 3])[:, 2]))


def _mug(rng: np.random.Generator, centre=(2.0, 1.0, 0.8)):
    """A mug body (cylinder r 0.04) with a thin vertical handle on its +x side."""
    c = np.array(centre)
    theta = rng.uniform(0, 2 * np.pi, 600)
    h = rng.uniform(-0.05, 0.05, 600)
    body = c + np.c_[0.04 * np.cos(theta), 0.04 * np.sin(theta), h]
    handle = c + np.c_[rng.uniform(0.045, 0.07, 150), rng.uniform(-0.006, 0.006, 150), rng.uniform(-0.03, 0.03, 150)]
    return handle, np.vstack([body, handle])


def test_handle_is_approached_from_outside_with_jaws_across_its_thin_side() -> None:
    handle, mug = _mug(np.random.default_rng(0))
    plan = plan_grasp(handle, mug, approach_pitch=0.0)
    np.testing.assert_allclose(plan.approach, [-1.0, 0.0, 0.0], atol=0.05)  # pushed towards the body
    tilted = plan_grasp(handle, mug)  # default: tilted down 0.3 rad, same heading
    np.testing.assert_allclose(tilted.approach, [-np.cos(0.3), 0.0, -np.sin(0.3)], atol=0.05)
    assert is_rigid(plan.T_map_grasp) and is_rigid(plan.T_map_pregrasp)
    jaw_axis = plan.T_map_grasp[:3, 2]
    assert abs(jaw_axis[1]) > 0.95  # the handle is thin along y: the jaws close along y
    assert plan.part_thickness == pytest.approx(0.012, abs=0.002)
    # The handle lies between the jaw faces (its span without the 5 % extremes), the fixed
    # jaw's face half the margin short of it, and as deep as its centroid (the palm is clear).
    local = _in_tcp(plan, handle)
    jaws = z1_jaws()
    lo, hi = span(local[:, 2])
    assert lo - jaws.fixed_face == pytest.approx(0.005, abs=1e-6)
    assert plan.gripper_open == pytest.approx(-np.pi / 2)  # wide open: the jaw sweeps the region
    narrow = plan_grasp(handle, mug, approach_pitch=0.0, open_fully=False)
    assert hi < jaws.fixed_face + jaws_gap(narrow)
    assert np.mean(local[:, 0]) == pytest.approx(0.0, abs=1e-9)
    assert local[:, 0].min() > jaws.palm_x
    # Pre-grasp is outside the handle, on the approach line, the push ends at the grasp.
    pre = plan.T_map_pregrasp[:3, 3]
    assert pre[0] > handle[:, 0].max() + 0.05
    assert plan.push_distance == pytest.approx(np.linalg.norm(plan.T_map_grasp[:3, 3] - pre))
    assert plan.T_map_lift[2, 3] == pytest.approx(plan.T_map_grasp[2, 3] + 0.10)
    # Opening leaves room for the handle; closing is the closed gripper.
    assert -np.pi / 2 <= narrow.gripper_open < gripper_angle_for_gap(plan.part_thickness) <= 0.0
    assert plan.gripper_close == 0.0


def test_centred_part_is_approached_from_the_robot_side() -> None:
    rng = np.random.default_rng(1)
    obj = rng.uniform([-0.008, -0.03, 0], [0.008, 0.03, 0.1], (300, 3))  # a thin plate across the view
    part = obj[obj[:, 2] > 0.08]
    plan = plan_grasp(part, obj, from_xy=np.array([-1.0, 0.0]), approach_pitch=0.0)
    np.testing.assert_allclose(plan.approach, [1.0, 0.0, 0.0], atol=0.05)
    assert plan_grasp(part, obj).approach[2] == pytest.approx(-1.0)  # no robot side: from above


def _lying_tool(rng: np.random.Generator, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """A 28 mm grip (its upper half, as a camera sees it) and a thin shank lying on a bench at
    z 0.8, the grip on the -x side of the tool, the tool turned `yaw` rad: (grip, tool)."""
    theta = rng.uniform(0, np.pi, 300)
    grip = np.c_[rng.uniform(-0.1, 0.0, 300), 0.014 * np.cos(theta), 0.014 + 0.014 * np.sin(theta)]
    shank = rng.uniform([0.0, -0.004, 0.01], [0.1, 0.004, 0.018], (100, 3))
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    at = np.array([2.0, 1.0, 0.8])
    return grip @ R.T + at, np.vstack([grip, shank]) @ R.T + at


@settings(max_examples=20, deadline=None)
@given(yaw=st.floats(-np.pi, np.pi))
def test_a_grip_in_line_with_the_approach_is_taken_from_above_not_by_its_end(yaw: float) -> None:
    # Pushed onto along its length the jaws would close on its end, a lever the wrist camera
    # cannot see behind the fixed jaw; from above they close across it, its length beside them.
    grip, tool = _lying_tool(np.random.default_rng(7), yaw)
    outward_plan = plan_grasp(grip, tool)  # the grip sticks out of the tool along its axis
    assert outward_plan.approach[2] == pytest.approx(-1.0)
    behind = grip.mean(axis=0)[:2] - 1.0 * np.array([np.cos(yaw), np.sin(yaw)])
    centred = grip[np.abs((grip - grip.mean(axis=0)) @ [np.cos(yaw), np.sin(yaw), 0.0]) < 0.03]
    end_on = approach_direction(grip, np.vstack([centred, grip]), from_xy=behind)  # the part at its centre
    assert end_on[2] == pytest.approx(-1.0)  # seen end-on: from above
    # a whole object keeps the robot's side, end-on or across (a banana fits no other way)
    np.testing.assert_allclose(
        approach_direction(tool, tool, from_xy=behind)[:2], [np.cos(yaw), np.sin(yaw)], atol=0.05
    )
    across = grip.mean(axis=0)[:2] - 1.0 * np.array([-np.sin(yaw), np.cos(yaw)])
    side = approach_direction(tool, tool, from_xy=across)  # seen across: from the robot's side
    np.testing.assert_allclose(side, [-np.sin(yaw), np.cos(yaw), 0.0], atol=0.05)
    along = np.array([np.cos(yaw) * np.cos(0.5), np.sin(yaw) * np.cos(0.5), -np.sin(0.5)])
    with pytest.raises(GraspError, match="runs along the part"):  # asked for: refused, with why
        plan_grasp(grip, tool, approach=along)
    steep = np.array([np.cos(yaw) * np.cos(1.0), np.sin(yaw) * np.cos(1.0), -np.sin(1.0)])
    jaw_axis = plan_grasp(grip, tool, approach=steep).T_map_grasp[:3, 2]  # the jaws close across the grip
    assert abs(float(jaw_axis @ [-np.sin(yaw), np.cos(yaw), 0.0])) > 0.9


def test_the_opening_is_the_urdf_jaws_gap_at_the_tcp() -> None:
    jaws = z1_jaws()
    # closed, the URDF's jaw faces are 12 mm apart at the TCP; the moving jaw (8 cm long, pivot
    # 51 mm behind the TCP) covers the TCP up to about 0.81 rad open, a 68 mm gap
    assert jaws.gap_at_tcp(0.0) == pytest.approx(0.012, abs=1e-9)
    assert max_jaw_gap() == pytest.approx(0.068, abs=0.001)
    assert jaws.tip_x == pytest.approx(0.03) and jaws.palm_x == pytest.approx(-0.04)
    gaps = np.linspace(0.012, max_jaw_gap(), 30)
    angles = [gripper_angle_for_gap(g) for g in gaps]
    assert np.all(np.diff(angles) < 0)  # wider = more open (negative)
    for g, a in zip(gaps, angles):
        assert jaws.gap_at_tcp(a) == pytest.approx(g, abs=2e-4)
    assert gripper_angle_for_gap(0.005) == 0.0  # narrower than the closed jaws: closed


def test_a_flat_object_on_a_table_is_gripped_across_its_width_from_above() -> None:
    """A pencil case (11 x 3 x 4 cm) on a desk: from the side the jaws would close over its
    4 cm height only with a jaw under it, in the desk; from above they close across its 3 cm
    width, the finger tips above the desk."""
    case = _shell([0.055, 0.015, 0.02])
    with pytest.raises(GraspError, match="below the surface"):
        plan_grasp(case, case, from_xy=np.array([1.0, -0.5]))  # side approach along y
    plan = plan_grasp(case, case, approach=np.array([0.0, 0.0, -1.0]))
    # the jaws close across the width (y), not along the length; a roll of 10-15 degrees may be
    # chosen for less rise above the desk
    assert abs(plan.T_map_grasp[1, 2]) > 0.95
    assert 0.022 < plan.part_thickness <= 0.04  # the 3 cm width or a little more across a slight roll
    assert _lowest_gripper_point(plan) >= 0.74 + 0.005 - 1e-9
    narrow = plan_grasp(case, case, approach=np.array([0.0, 0.0, -1.0]), open_fully=False)
    assert jaws_gap(narrow) >= narrow.part_thickness + 0.01 - 1e-6


def _shell(radii: list[float]) -> np.ndarray:
    """Points on an ellipsoid shell with these radii (m) standing on a desk at 0.74 m, above it."""
    rng = np.random.default_rng(3)
    u = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    shell = u * radii + [1.0, 0.5, 0.74 + radii[2]]
    return shell[shell[:, 2] >= 0.742]


def test_a_part_wider_than_the_swinging_jaw_holds_is_refused_with_its_width() -> None:
    """A computer mouse (11 x 6 x 4 cm): the jaws open 68 mm, but the moving jaw would meet its
    6 cm sides about 45 degrees off square and squeeze it out; the refusal names the width."""
    mouse = _shell([0.055, 0.03, 0.02])
    with pytest.raises(
        GraspError, match=r"5\d mm thick .* open 68 mm, but its swinging jaw holds squarely .* finger tips"
    ):
        plan_grasp(mouse, mouse, approach=np.array([0.0, 0.0, -1.0]))


@settings(max_examples=15, deadline=None)
@given(width=st.floats(0.01, 0.045), depth=st.floats(0.01, 0.04), yaw=st.floats(-np.pi, np.pi))
def test_whenever_a_grasp_is_planned_the_moving_jaw_meets_the_part_nearly_square(
    width: float, depth: float, yaw: float
) -> None:
    """Over boxes of every width the jaws might take, in any heading: a planned grasp has the
    closing moving jaw meet the part within PINCH_TILT of square; one that cannot is refused."""
    rng = np.random.default_rng(0)
    local = rng.uniform(-0.5, 0.5, size=(600, 3)) * [depth, width, 0.06] + [0.0, 0.0, 0.1]
    c, s_ = np.cos(yaw), np.sin(yaw)
    box = local @ np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]]) + [1.0, 0.5, 0.74]
    try:
        plan = plan_grasp(box, box, approach=np.array([0.0, 0.0, -1.0]))
    except GraspError as error:
        assert "thick" in str(error) or "below the surface" in str(error)
        return
    T = plan.T_map_grasp
    in_tcp = (box - T[:3, 3]) @ T[:3, :3]
    angle = z1_jaws().contact_angle(in_tcp)
    assert angle is not None and -angle <= PINCH_TILT + 1e-9


def jaws_gap(plan) -> float:
    gap = z1_jaws().gap_at_tcp(plan.gripper_open)
    assert gap is not None
    return gap


def test_table_points_bled_into_the_cluster_do_not_widen_the_object() -> None:
    """A stapler (15 x 3 x 5 cm) whose cluster also holds table-top points around it, out to
    17 cm: gripped from above across its 3 cm; from the side the jaws would close over its
    height with one under it, which the bled points still show reaches the table."""
    rng = np.random.default_rng(7)
    stapler = rng.uniform([-0.075, -0.015, 0.0], [0.075, 0.015, 0.05], (300, 3)) + [2.0, 1.0, 0.74]
    table = np.c_[rng.uniform(-0.085, 0.085, (40, 2)) + [2.0, 1.0], np.full(40, 0.74)]
    cluster = np.vstack([stapler, table])
    plan = plan_grasp(cluster, cluster, approach=np.array([0.0, 0.0, -1.0]))
    assert 0.022 < plan.part_thickness <= 0.03  # its 3 cm (5 % trimmed each side), not 17
    assert abs(plan.T_map_grasp[1, 2]) > 0.99  # across its width (y)
    assert _lowest_gripper_point(plan) >= 0.74 + 0.005 - 1e-9
    with pytest.raises(GraspError, match="below the surface"):
        plan_grasp(cluster, cluster, approach=np.array([0.0, np.cos(0.3), -np.sin(0.3)]))  # across it


def test_the_narrowest_cross_section_is_chosen() -> None:
    """A slat held up in the air (no support near), 3 cm by 9 cm across the approach along x
    and 2 cm deep: whatever the roll, the jaws close across its 3 cm side."""
    rng = np.random.default_rng(4)
    local = rng.uniform([-0.01, -0.015, -0.045], [0.01, 0.015, 0.045], (500, 3))
    bar = local + [0.0, 0.0, 1.0]
    support = np.vstack([bar, [[0.0, 0.0, 0.5]] * 30])  # the object stands far below the bar
    plan = plan_grasp(bar, support, approach=np.array([1.0, 0.0, 0.0]))
    assert abs(plan.T_map_grasp[1, 2]) > 0.99
    assert plan.part_thickness == pytest.approx(0.03, abs=0.003)
    turned = local[:, [0, 2, 1]] + [0.0, 0.0, 1.0]  # 9 cm along y, 3 cm along z: now the jaws close vertically
    plan = plan_grasp(turned, np.vstack([turned, [[0.0, 0.0, 0.5]] * 30]), approach=np.array([1.0, 0.0, 0.0]))
    assert abs(plan.T_map_grasp[2, 2]) > 0.99
    assert plan.T_map_grasp[2, 2] > 0  # the moving jaw on top


def test_a_tool_grip_on_a_bench_is_taken_from_above_with_the_tips_clear() -> None:
    rng = np.random.default_rng(5)
    theta = rng.uniform(0, np.pi, 300)  # the upper half of a lying 28 mm grip along x
    grip = np.c_[rng.uniform(-0.1, 0.0, 300), 0.014 * np.cos(theta), 0.8 + 0.014 + 0.014 * np.sin(theta)]
    head = rng.uniform([0.0, -0.004, 0.8], [0.1, 0.004, 0.808], (100, 3))
    tool = np.vstack([grip, head])
    plan = plan_grasp(grip, tool, approach=np.array([0.0, 0.0, -1.0]))
    assert plan.part_thickness == pytest.approx(0.028, abs=0.003)
    assert _lowest_gripper_point(plan) >= 0.8 + 0.005 - 1e-9
    local = _in_tcp(plan, grip)
    assert z1_jaws().palm_x < local[:, 0].mean() < z1_jaws().tip_x  # still between the jaws


@settings(max_examples=40, deadline=None)
@given(
    size=st.tuples(st.floats(0.01, 0.12), st.floats(0.01, 0.12), st.floats(0.01, 0.12)),
    yaw=st.floats(0.0, np.pi),
    heading=st.floats(-np.pi, np.pi),
    pitch=st.floats(0.0, 1.5),
    open_fully=st.booleans(),
)
def test_any_planned_grasp_fits_the_jaws_and_stays_above_the_support(size, yaw, heading, pitch, open_fully) -> None:
    """A box on a table approached from anywhere above the horizontal: a plan's span fits the
    opening with the margin, the opening is within the gripper's range, and no gripper box is
    below the table; otherwise the refusal says why."""
    rng = np.random.default_rng(0)
    local = rng.uniform(-0.5, 0.5, (300, 3)) * size
    c, s_ = np.cos(yaw), np.sin(yaw)
    box = local @ np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]]).T + [0.0, 0.0, 0.7 + size[2] / 2]
    approach = np.array([np.cos(pitch) * np.cos(heading), np.cos(pitch) * np.sin(heading), -np.sin(pitch)])
    try:
        plan = plan_grasp(box, box, approach=approach, open_fully=open_fully)
    except GraspError as error:
        assert any(why in str(error) for why in ("thick", "below the surface", "runs along the part"))
        return
    assert plan.part_thickness + 0.01 <= max_jaw_gap() + 1e-9
    assert -np.pi / 2 <= plan.gripper_open <= 0.0
    if not open_fully:
        assert jaws_gap(plan) >= plan.part_thickness + 0.01 - 1e-6
    assert _lowest_gripper_point(plan) >= float(np.percentile(box[:, 2], 2)) + 0.005 - 1e-6


def test_too_thick_part_and_bad_points_are_refused() -> None:
    rng = np.random.default_rng(2)
    block = rng.uniform(-0.05, 0.05, (200, 3))
    with pytest.raises(GraspError, match="thick across the jaws at its narrowest"):
        plan_grasp(block, block, approach=np.array([1.0, 0, 0]))
    with pytest.raises(GraspError, match="part_points"):
        plan_grasp(np.zeros((2, 3)), block)
    with pytest.raises(GraspError, match="object_points"):
        plan_grasp(block, np.full((5, 3), np.nan))


def test_push_is_a_straight_tcp_line() -> None:
    kin = Z1Kinematics()
    q0 = np.array([0.0, 1.6, -1.2, -0.3, 0.0, 0.0])
    T0 = kin.fk(q0)
    T1 = T0.copy()
    T1[:3, 3] += 0.08 * T0[:3, 0]  # push 8 cm along the approach (TCP x)
    path = linear_joint_path(kin, q0, T1)
    assert path is not None and len(path) >= 8
    for q in path:
        p = kin.fk(q)[:3, 3]
        off_line = (p - T0[:3, 3]) - ((p - T0[:3, 3]) @ T0[:3, 0]) * T0[:3, 0]
        assert np.linalg.norm(off_line) < 2e-3
    np.testing.assert_allclose(kin.fk(path[-1])[:3, 3], T1[:3, 3], atol=1e-3)


def test_straight_line_refuses_invalid_waypoints() -> None:
    kin = Z1Kinematics()
    q0 = np.array([0.0, 1.6, -1.2, -0.3, 0.0, 0.0])
    T1 = kin.fk(q0)
    T1[:3, 3] += np.array([0.0, 0.0, -0.05])
    assert linear_joint_path(kin, q0, T1) is not None
    assert linear_joint_path(kin, q0, T1, is_valid=lambda q: kin.fk(q)[2, 3] > T1[2, 3] + 0.02) is None


def test_a_part_that_fits_only_with_a_jaw_under_it_is_refused_naming_its_width() -> None:
    """A notebook (20 x 15 x 2 cm) flat on a desk, approached from the side: its 2 cm fits only
    with a jaw under it, in the desk; the refusal says so and names its width elsewhere and the
    jaws' 68 mm (a user, and the bench's refusal judge, learn why from the reason)."""
    from sim.judge import names_width

    notebook = _shell([0.1, 0.075, 0.01])
    with pytest.raises(GraspError, match="below the surface") as refusal:
        plan_grasp(notebook, notebook, from_xy=np.array([1.0, -0.5]))
    assert names_width(str(refusal.value)), str(refusal.value)
