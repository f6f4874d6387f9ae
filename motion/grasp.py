"""Grasp geometry for GeFF's open-push-close grasp: open the gripper, push it onto the part
along an approach direction, close, lift.

From the part's points (e.g. a mug's handle from a part query) and the object's points (the
whole mug), all (N, 3) in `map`:
- approach: from outside the object towards the part, i.e. along (part centroid - object
  centroid) reversed, flattened to horizontal (handles and drawer knobs are pushed onto
  sideways) and tilted down by `approach_pitch` (the housing behind the jaws then clears the
  counter the object stands on); a part at the object's centre (no outward direction) is
  approached from the robot's side (`from_xy`), or from above when that is unknown;
- jaw axis: the Z1's moving jaw swings about the TCP y axis, so the jaws close along TCP z; z is
  the part's thinnest direction across the approach (PCA), so the jaws close over its thin side;
- pre-grasp: the TCP `clearance` m (plus the finger tips' lead) short of the part's near side;
- grasp: the TCP at the part's centroid, `push_distance` = the straight push between the two;
- opening: the gripper angle giving the part's thickness (5th-95th percentile span across the
  jaws, robust to scattered points) plus `jaw_margin` between the jaws;
- lift: straight up by `lift_height`.
`linear_joint_path` turns a straight TCP move (the push, the lift) into joint waypoints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from drivers import z1_model
from drivers.transforms import Matrix4
from motion.ik import IKOptions, solve_pose
from motion.z1_kinematics import Z1Kinematics

FINGER_LEAD = 0.03
"""How far the finger tips reach beyond the TCP along the approach (m), from the URDF jaws."""
JAW_PIVOT_TO_TCP = 0.051
"""Distance (m) from the moving jaw's pivot to the TCP along x, from the URDF."""
GRIPPER_CLOSED = z1_model.GRIPPER_UPPER


class GraspError(ValueError):
    """The part cannot be grasped this way (too few points, too thick); says why."""


@dataclass(frozen=True)
class GraspPlan:
    """TCP poses in `map` (4x4), approach (3,) unit, distances m, gripper angles rad."""

    approach: NDArray[np.float64]
    T_map_pregrasp: Matrix4
    T_map_grasp: Matrix4
    T_map_lift: Matrix4
    push_distance: float
    gripper_open: float
    gripper_close: float
    part_thickness: float


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64] | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


def _points(p: NDArray[np.floating], name: str, min_points: int = 3) -> NDArray[np.float64]:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < min_points or not np.all(np.isfinite(a)):
        raise GraspError(f"plan_grasp.{name}: need >= {min_points} finite (N, 3) points, got shape {a.shape}")
    return a


def approach_direction(
    part: NDArray[np.float64], obj: NDArray[np.float64], from_xy: NDArray[np.floating] | None = None
) -> NDArray[np.float64]:
    """Unit direction the TCP travels during the push (map)."""
    c_part, c_obj = part.mean(axis=0), obj.mean(axis=0)
    outward = c_part - c_obj
    outward[2] = 0.0
    scale = float(np.max(np.ptp(obj, axis=0)))
    if np.linalg.norm(outward) > 0.1 * max(scale, 1e-3):
        a = _unit(-outward)
        assert a is not None
        return a
    if from_xy is not None:
        towards = np.array([c_part[0] - from_xy[0], c_part[1] - from_xy[1], 0.0])
        a = _unit(towards)
        if a is not None:
            return a
    return np.array([0.0, 0.0, -1.0])


def gripper_angle_for_gap(gap: float) -> float:
    """Gripper angle (rad, negative = open) that leaves `gap` m between the jaws at the TCP."""
    s = np.clip(gap / JAW_PIVOT_TO_TCP, 0.0, 1.0)
    return float(np.clip(-np.arcsin(s), z1_model.GRIPPER_LOWER, z1_model.GRIPPER_UPPER))


def plan_grasp(
    part_points: NDArray[np.floating],
    object_points: NDArray[np.floating],
    from_xy: NDArray[np.floating] | None = None,
    approach: NDArray[np.floating] | None = None,
    clearance: float = 0.08,
    jaw_margin: float = 0.01,
    lift_height: float = 0.10,
    approach_pitch: float = 0.3,
) -> GraspPlan:
    """The open-push-close grasp of a part (points in `map`); `approach` overrides the choice.
    A chosen sideways approach is tilted down by `approach_pitch` rad, so the gripper housing
    behind the jaws rides above the surface the object stands on."""
    part = _points(part_points, "part_points")
    obj = _points(object_points, "object_points")
    if approach is not None:
        a = _unit(np.asarray(approach, dtype=np.float64))
        if a is None:
            raise GraspError("plan_grasp.approach: must be non-zero")
    else:
        a = approach_direction(part, obj, from_xy)
        if abs(a[2]) < 1e-9 and approach_pitch:
            a = np.cos(approach_pitch) * a + np.sin(approach_pitch) * np.array([0.0, 0.0, -1.0])
    c = part.mean(axis=0)
    rel = part - c
    # Thinnest direction across the approach (PCA in the plane normal to it): jaws close along it.
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = _unit(helper - (helper @ a) * a)
    assert u is not None
    basis = np.column_stack([u, np.cross(a, u)])  # (3, 2), orthonormal, normal to a
    flat = rel @ basis
    _, _, vt = np.linalg.svd(flat - flat.mean(axis=0), full_matrices=False)
    z = basis @ vt[-1]
    if z[2] < 0:  # keep the moving jaw on top where possible (sign is free)
        z = -z
    y = np.cross(z, a)
    R = np.column_stack([a, y, z])
    # A percentile span, not max - min: fused perception points scatter a few mm around the
    # surface and a single outlier must not make a handle look too thick to grasp.
    across_z = rel @ z
    thickness = float(np.percentile(across_z, 95) - np.percentile(across_z, 5))
    max_gap = JAW_PIVOT_TO_TCP
    if thickness + jaw_margin > max_gap:
        raise GraspError(
            f"plan_grasp: part is {thickness:.3f} m thick across the jaws; the Z1 gripper opens "
            f"to at most {max_gap - jaw_margin:.3f} m with {jaw_margin} m margin"
        )
    near = float(np.percentile(rel @ a, 2))
    T_grasp = np.eye(4)
    T_grasp[:3, :3] = R
    T_grasp[:3, 3] = c
    T_pre = T_grasp.copy()
    T_pre[:3, 3] = c + (near - clearance - FINGER_LEAD) * a
    T_lift = T_grasp.copy()
    T_lift[2, 3] += lift_height
    return GraspPlan(
        approach=a,
        T_map_pregrasp=T_pre,
        T_map_grasp=T_grasp,
        T_map_lift=T_lift,
        push_distance=float(np.linalg.norm(T_grasp[:3, 3] - T_pre[:3, 3])),
        gripper_open=gripper_angle_for_gap(thickness + jaw_margin),
        gripper_close=GRIPPER_CLOSED,
        part_thickness=thickness,
    )


def linear_joint_path(
    kin: Z1Kinematics,
    q_start: NDArray[np.floating],
    T_arm_goal: Matrix4,
    step: float = 0.01,
    max_joint_step: float = 0.2,
    is_valid: Callable[[NDArray[np.float64]], bool] | None = None,
) -> NDArray[np.float64] | None:
    """Joint waypoints (K, 6) moving the TCP on a straight line (position interpolated,
    orientation slerped) from its pose at `q_start` to `T_arm_goal`, IK seeded from the
    previous waypoint; None if a waypoint has no IK, fails `is_valid` (e.g. a self-collision
    check: the push is meant to touch the object, so scene checks are the caller's choice) or
    the joints would jump."""
    from scipy.spatial.transform import Rotation, Slerp

    q = np.asarray(q_start, dtype=np.float64)
    T0 = kin.fk(q)
    T1 = np.asarray(T_arm_goal, dtype=np.float64)
    n = max(1, int(np.ceil(np.linalg.norm(T1[:3, 3] - T0[:3, 3]) / step)))
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))
    out = [q]
    options = IKOptions(max_seeds=1)
    for k in range(1, n + 1):
        s = k / n
        T = np.eye(4)
        T[:3, :3] = slerp([s]).as_matrix()[0]
        T[:3, 3] = (1 - s) * T0[:3, 3] + s * T1[:3, 3]
        result = solve_pose(kin, T, q_seed=out[-1], options=options)
        if not result.success or result.q is None or np.max(np.abs(result.q - out[-1])) > max_joint_step:
            return None
        if is_valid is not None and not is_valid(result.q):
            return None
        out.append(result.q)
    return np.array(out)
