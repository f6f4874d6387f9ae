"""Shared helpers for the sim tests: small worlds and a MuJoCo-Jacobian IK for reaching."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.world_spec import parse_world

TABLE_WORLD = """
name: grasp_bench
bounds: [[-2, -2], [3, 2]]
robot_start: [0, 0, 0]
receptacles:
  - {name: bench_table, kind: table, label: table, pose: [1.05, 0, 0], size: [0.7, 0.8, 0.72]}
objects:
  - {name: block, template: toy_block, scale: 0.6, on: bench_table, at: [-0.2, 0.0]}  # 30 mm: the jaws pinch it near parallel
  - {name: cup, template: mug, on: bench_table, at: [-0.2, 0.22], yaw: 180}
"""


@pytest.fixture
def table_world():
    return parse_world(TABLE_WORLD, source="grasp_bench.yaml")


def solve_ik(world, target_pos, target_R, q0, iters=300, restarts=12):
    """Best of damped-least-squares runs from q0 and seeded random starts; raises if unreachable."""
    rng = np.random.default_rng(0)
    b = world.built
    jnt = world.model.dof_jntid[b.arm_dof[:6]]
    lo, hi = world.model.jnt_range[jnt, 0], world.model.jnt_range[jnt, 1]
    best, best_err = None, np.inf
    for k in range(restarts):
        start = q0 if k == 0 else rng.uniform(lo, hi)
        q, err = _dls(world, target_pos, target_R, start, iters)
        if err < best_err:
            best, best_err = q, err
        if err < 1e-4:
            break
    assert best_err < 1e-3, f"IK did not converge (residual {best_err:.4f})"
    return best


def _dls(world, target_pos, target_R, q0, iters):
    """Joints 1..6 putting `gripper_tcp` at target_pos with rotation target_R (world frame).

    Damped least squares on MuJoCo's body Jacobian, on a scratch MjData (the test's oracle).
    """
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[:] = world.data.qpos
    b = world.built
    q = np.array(q0, dtype=float)
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    jnt = m.dof_jntid[b.arm_dof[:6]]
    lo, hi = m.jnt_range[jnt, 0], m.jnt_range[jnt, 1]
    for _ in range(iters):
        d.qpos[b.arm_qpos[:6]] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        p = d.xpos[b.tcp_body]
        R = d.xmat[b.tcp_body].reshape(3, 3)
        err_p = np.asarray(target_pos) - p
        err_r = Rotation.from_matrix(np.asarray(target_R) @ R.T).as_rotvec()
        err = np.concatenate([err_p, 0.5 * err_r])
        if np.linalg.norm(err) < 1e-5:
            break
        mujoco.mj_jacBody(m, d, jacp, jacr, b.tcp_body)
        J = np.vstack([jacp[:, b.arm_dof[:6]], 0.5 * jacr[:, b.arm_dof[:6]]])
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(6), err)
        dq *= min(1.0, 0.1 / max(np.abs(dq).max(), 1e-12))  # small steps: no overshoot into limits
        q = np.clip(q + dq, lo, hi)
    return q, float(np.linalg.norm(err))


def move_arm(world, q, gripper, duration, steps=50):
    """Interpolate the arm's targets from where they are to (q, gripper) over `duration` s."""
    start = world._arm_target.copy()
    goal = np.append(q, gripper)
    for k in range(1, steps + 1):
        world.command_arm(start + (goal - start) * k / steps)
        world.step(duration / steps)
