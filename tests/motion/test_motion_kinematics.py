"""Z1 model, forward kinematics, Jacobians, IK and collision: behaviour through the public API."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from drivers import z1_model
from motion.collision import ArmCollision, Box, CollisionScene
from motion.ik import IKOptions, reach, solve_pose, solve_position
from motion.z1_kinematics import KinematicsError, Z1Kinematics

# Joint table of HARDWARE.md ("Z1 kinematics"), typed in independently of the URDF.
TABLE = [
    ((0, 0, 0.0585), "z"),
    ((0, 0, 0.045), "y"),
    ((-0.35, 0, 0), "y"),
    ((0.218, 0, 0.057), "y"),
    ((0.07, 0, 0), "z"),
    ((0.0492, 0, 0), "x"),
]
STATOR_AND_TCP = np.array([0.051 + 0.1, 0.0, 0.0])


def hand_fk(q: np.ndarray) -> np.ndarray:
    """TCP pose by chaining the table's translations and axis rotations by hand."""
    T = np.eye(4)
    for (xyz, axis), angle in zip(TABLE, q):
        step = np.eye(4)
        step[:3, 3] = xyz
        rot = np.eye(4)
        rot[:3, :3] = Rotation.from_euler(axis, angle).as_matrix()
        T = T @ step @ rot
    tool = np.eye(4)
    tool[:3, 3] = STATOR_AND_TCP
    return T @ tool


@pytest.fixture(scope="module")
def kin() -> Z1Kinematics:
    return Z1Kinematics()


@pytest.fixture(scope="module")
def collision(kin: Z1Kinematics) -> ArmCollision:
    return ArmCollision(kin.copy())


joint_configs = st.tuples(
    *[st.floats(float(lo), float(hi)) for lo, hi in zip(z1_model.ARM_LOWER, z1_model.ARM_UPPER)]
).map(np.array)


def test_limits_come_from_the_urdf() -> None:
    assert z1_model.ARM_LOWER[1] == 0.0 and z1_model.ARM_UPPER[1] == pytest.approx(2.9670597283903604)
    assert z1_model.ARM_UPPER[2] == 0.0 and z1_model.ARM_LOWER[2] == pytest.approx(-2.8797932657906435)
    assert np.all(z1_model.ARM_MAX_VELOCITY == 3.1415)
    assert z1_model.ARM_MAX_EFFORT[1] == 60.0
    assert (z1_model.GRIPPER_LOWER, z1_model.GRIPPER_UPPER) == (pytest.approx(-np.pi / 2), 0.0)


def test_fk_at_rest_matches_the_joint_table(kin: Z1Kinematics) -> None:
    # Folded rest pose: x = -0.35 + 0.218 + 0.07 + 0.0492 + 0.051 + 0.1, z = 0.0585 + 0.045 + 0.057.
    T = kin.fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [0.1382, 0.0, 0.1605], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)


def test_fk_shoulder_up_by_hand(kin: Z1Kinematics) -> None:
    # joint2 = pi/2 swings the chain's (0.1382, 0, 0.057) about y at the shoulder (z 0.1035).
    T = kin.fk(np.array([0.0, np.pi / 2, 0, 0, 0, 0]))
    np.testing.assert_allclose(T[:3, 3], [0.057, 0.0, 0.1035 - 0.1382], atol=1e-12)
    T = kin.fk(np.array([np.pi / 2, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.1382, 0.1605], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(q=joint_configs)
def test_fk_matches_hand_chain_everywhere(kin: Z1Kinematics, q: np.ndarray) -> None:
    np.testing.assert_allclose(kin.fk(q), hand_fk(q), atol=1e-10)


@settings(max_examples=20, deadline=None)
@given(q=joint_configs)
def test_jacobian_matches_finite_differences(kin: Z1Kinematics, q: np.ndarray) -> None:
    q = np.clip(q, kin.lower + 1e-4, kin.upper - 1e-4)
    J = kin.jacobian(q)
    eps = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = eps
        dp = (kin.fk(q + dq)[:3, 3] - kin.fk(q - dq)[:3, 3]) / (2 * eps)
        np.testing.assert_allclose(J[:3, j], dp, atol=1e-6)


def test_bad_configuration_is_rejected(kin: Z1Kinematics) -> None:
    with pytest.raises(KinematicsError, match="6 finite"):
        kin.fk(np.zeros(5))
    with pytest.raises(KinematicsError, match="6 finite"):
        kin.fk(np.array([0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(KinematicsError, match="no frame"):
        kin.fk(np.zeros(6), frame="nope")


def _collision_free(collision: ArmCollision, q: np.ndarray) -> bool:
    return not collision.self_collision(q)


# The IK is damped least squares from a few seeds, so it has a small, measured failure rate on
# random reachable poses (about 1 in 300 with 20 seeds, 1 in 1500 with 60: poses whose only
# solutions lie on another branch with joints near their limits; docs/motion.md). A randomised
# run of 40 examples would then fail CI now and then, so these round trips use hypothesis's
# fixed example sequence: still 40 varied configurations, the same ones every run.
ROUND_TRIP = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.filter_too_much]
)


@ROUND_TRIP
@given(q=joint_configs)
def test_ik_pose_round_trip(kin: Z1Kinematics, collision: ArmCollision, q: np.ndarray) -> None:
    T = kin.fk(q)
    result = solve_pose(kin, T, options=IKOptions(max_seeds=20))
    assert result.success, result
    assert kin.within_limits(result.q)
    T_found = kin.fk(result.q)
    assert np.linalg.norm(T_found[:3, 3] - T[:3, 3]) <= 1e-3
    angle = Rotation.from_matrix(T_found[:3, :3].T @ T[:3, :3]).magnitude()
    assert angle <= 1e-2


@ROUND_TRIP
@given(q=joint_configs)
def test_ik_position_with_approach_round_trip(kin: Z1Kinematics, q: np.ndarray) -> None:
    T = kin.fk(q)
    result = solve_position(kin, T[:3, 3], approach=T[:3, 0])
    assert result.success, result
    assert kin.within_limits(result.q)
    T_found = kin.fk(result.q)
    assert np.linalg.norm(T_found[:3, 3] - T[:3, 3]) <= 1e-3
    assert np.degrees(np.arccos(np.clip(T_found[:3, 0] @ T[:3, 0], -1, 1))) <= 1.0


def test_ik_honours_limits_for_an_unreachable_target(kin: Z1Kinematics) -> None:
    result = solve_position(kin, np.array([2.0, 0.0, 0.2]), options=IKOptions(max_seeds=3))
    assert not result.success
    assert result.q is not None and kin.within_limits(result.q)


def test_ik_rejects_bad_targets(kin: Z1Kinematics) -> None:
    with pytest.raises(KinematicsError, match="orthonormal"):
        solve_pose(kin, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(KinematicsError, match="approach"):
        solve_position(kin, np.array([0.4, 0, 0.2]), approach=np.zeros(3))


def test_reach_from_a_base_pose(kin: Z1Kinematics) -> None:
    from drivers.transforms import se2

    T_map_base = se2(1.0, 2.0, np.pi / 2, z=0.58)
    # 0.5 m ahead of the mount (map +y, since the base faces +y) and 0.3 m above it.
    p = np.array([1.0, 2.0 + 0.2 + 0.5, 0.58 + 0.12 + 0.3])
    result = reach(kin, T_map_base, p, approach_map=np.array([0.0, 1.0, 0.0]))
    assert result.success
    T_map_tcp = T_map_base @ kin.T_base_arm @ kin.fk(result.q)
    np.testing.assert_allclose(T_map_tcp[:3, 3], p, atol=1e-3)
    far = reach(kin, T_map_base, p + np.array([0.0, 3.0, 0.0]))
    assert not far.success and "out of reach" in far.reason


def test_rest_pose_is_free_of_self_collision(collision: ArmCollision) -> None:
    assert collision.colliding_pairs(np.zeros(6)) == []


def test_gripper_folded_into_the_base_self_collides(kin: Z1Kinematics, collision: ArmCollision) -> None:
    # From the folded rest pose, pitching the wrist down drives it into the upper arm.
    q = np.array([0.0, 0.0, 0.0, 1.5, 0.0, 0.0])
    hits = collision.colliding_pairs(q)
    assert hits and all(not name.startswith("scene") for pair in hits for name in pair)


def _tcp_scene_cases(kin: Z1Kinematics):
    q = np.array([0.0, 1.5, -1.0, -0.5, 0.0, 0.0])
    p = kin.fk(q)[:3, 3]
    return q, p


def test_scene_box_points_and_distance_function_collide(kin: Z1Kinematics) -> None:
    collision = ArmCollision(kin.copy())
    q, p = _tcp_scene_cases(kin)
    T_box = np.eye(4)
    T_box[:3, 3] = p
    T_map_arm = np.eye(4)
    T_map_arm[:3, 3] = [5.0, -1.0, 0.7]
    p_map = p + T_map_arm[:3, 3]
    T_box[:3, 3] = p_map
    collision.set_scene(CollisionScene(boxes=[Box(np.full(3, 0.05), T_box)]), T_map_arm)
    assert collision.scene_collision(q) and not collision.scene_collision(np.zeros(6))
    pts = p_map + np.random.default_rng(0).uniform(-0.02, 0.02, (200, 3))
    collision.set_scene(CollisionScene(points=pts), T_map_arm)
    assert collision.scene_collision(q) and not collision.scene_collision(np.zeros(6))
    collision.set_scene(CollisionScene(distance=lambda x: np.linalg.norm(x - p_map, axis=1) - 0.02), T_map_arm)
    assert collision.scene_collision(q) and not collision.scene_collision(np.zeros(6))
    assert not collision.self_collision(q)


def test_scene_margin_keeps_links_away_from_obstacles(kin: Z1Kinematics) -> None:
    q = np.array([0.0, 1.5, -1.0, -0.5, 0.0, 0.0])
    tight, padded = ArmCollision(kin.copy(), scene_margin=0.0), ArmCollision(kin.copy(), scene_margin=0.02)

    def box_at(x: float) -> CollisionScene:
        T = np.eye(4)
        T[:3, 3] = [x, 0.0, kin.fk(q)[2, 3]]
        return CollisionScene(boxes=[Box(np.full(3, 0.05), T)])

    lo, hi = kin.fk(q)[0, 3], 1.5  # box touching the TCP .. far away: bisect the contact
    for _ in range(30):
        mid = (lo + hi) / 2
        tight.set_scene(box_at(mid), np.eye(4))
        lo, hi = (mid, hi) if tight.scene_collision(q) else (lo, mid)
    gap_1cm = box_at(hi + 0.01)
    tight.set_scene(gap_1cm, np.eye(4))
    padded.set_scene(gap_1cm, np.eye(4))
    assert not tight.scene_collision(q) and padded.scene_collision(q)


def test_the_b1_body_is_an_obstacle(kin: Z1Kinematics, collision: ArmCollision) -> None:
    # Shoulder swung fully forward, forearm folded back down: the wrist goes into the body.
    q = np.array([0.0, 2.9, -0.5, 0.0, 0.0, 0.0])
    assert not collision.self_collision(q)
    assert any(name.startswith("robot_body") for pair in collision.colliding_pairs(q) for name in pair)
    assert not collision.scene_collision(np.zeros(6))  # resting folded on top of it is fine
