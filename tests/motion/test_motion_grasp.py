"""Open-push-close grasp geometry from part and object points."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.transforms import is_rigid
from motion.grasp import GraspError, gripper_angle_for_gap, linear_joint_path, max_jaw_gap, plan_grasp, z1_jaws
from motion.z1_kinematics import Z1Kinematics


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
    np.testing.assert_allclose(plan.T_map_grasp[:3, 3], handle.mean(axis=0), atol=1e-9)
    # Pre-grasp is outside the handle, on the approach line, the push ends at the grasp.
    pre = plan.T_map_pregrasp[:3, 3]
    assert pre[0] > handle[:, 0].max() + 0.05
    assert plan.push_distance == pytest.approx(np.linalg.norm(plan.T_map_grasp[:3, 3] - pre))
    assert plan.T_map_lift[2, 3] == pytest.approx(plan.T_map_grasp[2, 3] + 0.10)
    # Opening leaves room for the handle; closing is the closed gripper.
    assert -np.pi / 2 <= plan.gripper_open < gripper_angle_for_gap(plan.part_thickness) <= 0.0
    assert plan.gripper_close == 0.0


def test_centred_part_is_approached_from_the_robot_side() -> None:
    rng = np.random.default_rng(1)
    obj = rng.uniform([-0.03, -0.008, 0], [0.03, 0.008, 0.1], (300, 3))  # a thin plate
    part = obj[obj[:, 2] > 0.08]
    plan = plan_grasp(part, obj, from_xy=np.array([-1.0, 0.0]), approach_pitch=0.0)
    np.testing.assert_allclose(plan.approach, [1.0, 0.0, 0.0], atol=0.05)
    assert plan_grasp(part, obj).approach[2] == pytest.approx(-1.0)  # no robot side: from above


def test_the_largest_opening_is_the_urdf_jaws_gap_at_the_tcp() -> None:
    jaws = z1_jaws()
    # closed, the URDF's jaw faces are 12 mm apart at the TCP; the moving jaw (8 cm long, pivot
    # 51 mm behind the TCP) covers the TCP up to about 0.81 rad open, a 68 mm gap
    assert jaws.gap_at_tcp(0.0) == pytest.approx(0.012, abs=1e-9)
    assert max_jaw_gap() == pytest.approx(0.068, abs=0.001)
    assert jaws.tip_x == pytest.approx(0.03) and jaws.palm_x == pytest.approx(-0.04)


def test_a_part_wider_than_the_old_51_mm_limit_but_within_the_jaws_is_planned() -> None:
    """A 45 mm thick part (a computer mouse's width): 0.045 + 0.01 margin fits the 68 mm jaws."""
    rng = np.random.default_rng(6)
    part = rng.uniform([-0.05, -0.0225, -0.1], [0.05, 0.0225, 0.1], (400, 3)) + [1.0, 0.0, 1.0]
    plan = plan_grasp(part, part, approach=np.array([1.0, 0.0, 0.0]))
    assert plan.part_thickness == pytest.approx(0.0405, abs=0.003)  # its 5th-95th percentile span
    with pytest.raises(GraspError, match="opens to at most 0.058"):
        plan_grasp(part * [1, 1.8, 1], part * [1, 1.8, 1], approach=np.array([1.0, 0.0, 0.0]))


def test_too_thick_part_and_bad_points_are_refused() -> None:
    rng = np.random.default_rng(2)
    block = rng.uniform(-0.05, 0.05, (200, 3))
    with pytest.raises(GraspError, match="thick"):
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
