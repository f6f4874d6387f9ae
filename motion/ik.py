"""Inverse kinematics for the Z1: full 6-DOF poses, or a position with an approach axis.

Damped least squares (Levenberg-Marquardt style) on pinocchio Jacobians, written here because
the six-joint arm needs no optimiser dependency and this gives a few-hundred-microsecond solve
we can benchmark: each step is clipped into the joint limits (a projected step, so a joint that
hits a limit stays there while the others keep reducing the error), and the solve restarts from
further seeds (a yaw-aimed heuristic pose, then uniform random samples from a seeded generator,
so results are deterministic) when it stalls, ends outside tolerance or fails `is_valid`
(e.g. a collision check). Damping keeps steps bounded near singularities (the folded rest pose,
the stretched arm).

Frames: targets are in the `arm` frame (`link00`) unless the function says `map`; the tool is
`gripper_tcp`, whose x axis is the approach direction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from drivers.transforms import Matrix4
from motion.z1_kinematics import SHOULDER_IN_ARM, KinematicsError, Z1Kinematics

Validity = Callable[[NDArray[np.float64]], bool]


@dataclass(frozen=True)
class IKOptions:
    """Solver settings. Tolerances: m for position, rad for orientation / approach angle."""

    max_iterations: int = 150
    damping: float = 1e-4
    max_step: float = 0.4
    position_tolerance: float = 1e-3
    orientation_tolerance: float = 1e-2
    max_seeds: int = 20
    stall_iterations: int = 25


@dataclass(frozen=True)
class IKResult:
    """Outcome of an IK solve. `q` (6,) rad is the best configuration found (None if none
    passed `is_valid`); `success` means within tolerance, within limits and valid."""

    success: bool
    q: NDArray[np.float64] | None
    position_error: float
    orientation_error: float
    iterations: int
    seeds_tried: int
    reason: str = ""


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _placement_and_jacobian(
    kin: Z1Kinematics, q: NDArray[np.float64], ref: pin.ReferenceFrame
) -> tuple[pin.SE3, NDArray[np.float64]]:
    """TCP placement and its (6, 6) Jacobian at `q` from one kinematics pass."""
    pin.computeJointJacobians(kin.model, kin.data, kin.full_q(q))
    M = pin.updateFramePlacement(kin.model, kin.data, kin.tcp_id)
    J = pin.getFrameJacobian(kin.model, kin.data, kin.tcp_id, ref)[:, :6]
    return M, J


def _check_pose(T: Matrix4, where: str) -> Matrix4:
    a = np.asarray(T, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise KinematicsError(f"{where}: target must be a finite 4x4 pose")
    R = a[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise KinematicsError(f"{where}: target rotation is not orthonormal/right-handed")
    return a


def _check_vec(v: NDArray[np.floating], where: str, unit: bool = False) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise KinematicsError(f"{where}: need a finite 3-vector, got {v!r}")
    if unit:
        n = np.linalg.norm(a)
        if n < 1e-9:
            raise KinematicsError(f"{where}: approach axis must be non-zero")
        a = a / n
    return a


def _seeds(
    kin: Z1Kinematics, p_target: NDArray[np.float64], q_seed: NDArray[np.float64] | None, rng: np.random.Generator
):
    if q_seed is not None:
        yield np.clip(np.asarray(q_seed, dtype=np.float64), kin.lower, kin.upper)
    yaw = float(np.arctan2(p_target[1], p_target[0]))
    for yaw_try in (yaw, yaw - np.pi if yaw > 0 else yaw + np.pi):
        heuristic = np.array([yaw_try, 1.5, -1.2, 0.0, 0.0, 0.0])
        yield np.clip(heuristic, kin.lower, kin.upper)
    while True:
        yield kin.random_configuration(rng)


def _solve(
    kin: Z1Kinematics,
    residual: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64], float, float]],
    p_target: NDArray[np.float64],
    q_seed: NDArray[np.float64] | None,
    options: IKOptions,
    rng: np.random.Generator | None,
    is_valid: Validity | None,
) -> IKResult:
    rng = rng if rng is not None else np.random.default_rng(0)
    best: tuple[float, NDArray[np.float64], float, float] | None = None
    total_iterations = 0
    seeds = _seeds(kin, p_target, q_seed, rng)
    reason = "no seed converged"
    for n_seed in range(1, options.max_seeds + 1):
        q = next(seeds)
        best_err, since_best = np.inf, 0
        for _ in range(options.max_iterations):
            total_iterations += 1
            err, J, pos_err, rot_err = residual(q)
            if pos_err <= options.position_tolerance and rot_err <= options.orientation_tolerance:
                if is_valid is None or is_valid(q):
                    return IKResult(True, q, pos_err, rot_err, total_iterations, n_seed)
                reason = "solutions found were invalid (collision)"
                break
            score = pos_err + 0.1 * rot_err
            if score < best_err - 1e-7:
                best_err, since_best = score, 0
            else:
                since_best += 1
                if since_best > options.stall_iterations:
                    break
            JJt = J @ J.T
            dq = J.T @ np.linalg.solve(JJt + options.damping * np.eye(len(err)), err)
            step = np.max(np.abs(dq))
            if step > options.max_step:
                dq *= options.max_step / step
            q = np.clip(q + dq, kin.lower, kin.upper)
        _, _, pos_err, rot_err = residual(q)
        score = pos_err + 0.1 * rot_err
        if best is None or score < best[0]:
            best = (score, q.copy(), pos_err, rot_err)
    assert best is not None
    q_best = best[1] if (is_valid is None or is_valid(best[1])) else None
    return IKResult(False, q_best, best[2], best[3], total_iterations, options.max_seeds, reason)


def solve_pose(
    kin: Z1Kinematics,
    T_arm_target: Matrix4,
    q_seed: NDArray[np.floating] | None = None,
    options: IKOptions = IKOptions(),
    rng: np.random.Generator | None = None,
    is_valid: Validity | None = None,
) -> IKResult:
    """Joint angles putting the TCP at the 6-DOF pose `T_arm_target` (arm frame)."""
    T = _check_pose(T_arm_target, "solve_pose")
    target = pin.SE3(T)

    def residual(q: NDArray[np.float64]):
        M, J = _placement_and_jacobian(kin, q, pin.ReferenceFrame.LOCAL)
        iMd = M.actInv(target)
        err = pin.log6(iMd).vector
        # d(log6(M^-1 T))/dq = -Jlog6(iMd^-1) J_local; solve for the step that cancels err.
        Jt = pin.Jlog6(iMd.inverse()) @ J
        return err, Jt, float(np.linalg.norm(T[:3, 3] - M.translation)), float(np.linalg.norm(err[3:]))

    return _solve(kin, residual, T[:3, 3], None if q_seed is None else np.asarray(q_seed), options, rng, is_valid)


def solve_position(
    kin: Z1Kinematics,
    p_arm: NDArray[np.floating],
    approach: NDArray[np.floating] | None = None,
    q_seed: NDArray[np.floating] | None = None,
    options: IKOptions = IKOptions(),
    rng: np.random.Generator | None = None,
    is_valid: Validity | None = None,
) -> IKResult:
    """Joint angles putting the TCP at `p_arm` (m, arm frame); if `approach` (3,) is given,
    the TCP's x axis points along it (roll about it is free). `orientation_error` is then the
    angle (rad) between the two; it is 0 for position-only solves."""
    p = _check_vec(p_arm, "solve_position.p_arm")
    a = None if approach is None else _check_vec(approach, "solve_position.approach", unit=True)
    ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def residual(q: NDArray[np.float64]):
        M, J = _placement_and_jacobian(kin, q, ref)
        e_pos = p - M.translation
        pos_err = float(np.linalg.norm(e_pos))
        if a is None:
            return e_pos, J[:3], pos_err, 0.0
        x = M.rotation[:, 0]
        # dx/dt = w x x = -[x]_x w: the axis error's Jacobian from the angular rows.
        J_axis = -_skew(x) @ J[3:]
        angle = float(np.arccos(np.clip(x @ a, -1.0, 1.0)))
        return np.concatenate([e_pos, a - x]), np.vstack([J[:3], J_axis]), pos_err, angle

    return _solve(kin, residual, p, None if q_seed is None else np.asarray(q_seed), options, rng, is_valid)


def reach(
    kin: Z1Kinematics,
    T_map_base: Matrix4,
    p_map: NDArray[np.floating],
    approach_map: NDArray[np.floating] | None = None,
    q_seed: NDArray[np.floating] | None = None,
    options: IKOptions = IKOptions(),
    is_valid: Validity | None = None,
    margin: float = 0.0,
) -> IKResult:
    """Can the arm, with the base at `T_map_base`, put the TCP at `p_map` (approaching along
    `approach_map`, both in `map`)? The reach-sphere test rejects far targets without a solve."""
    T_base = _check_pose(T_map_base, "reach.T_map_base")
    p = _check_vec(p_map, "reach.p_map")
    T_map_arm = T_base @ kin.T_base_arm
    R_arm_map = T_map_arm[:3, :3].T
    p_arm = R_arm_map @ (p - T_map_arm[:3, 3])
    if not kin.may_reach(p_arm, margin):
        dist = float(np.linalg.norm(p_arm - SHOULDER_IN_ARM))
        return IKResult(False, None, dist, np.inf, 0, 0, f"target {dist:.2f} m from the shoulder: out of reach")
    a_arm = None if approach_map is None else R_arm_map @ _check_vec(approach_map, "reach.approach_map", unit=True)
    return solve_position(kin, p_arm, a_arm, q_seed, options, None, is_valid)
