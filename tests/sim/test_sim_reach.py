"""Every object on a receptacle in the built-in worlds is within the Z1's reach from a standing B1."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.catalog import BUILTIN_WORLDS, load_world
from sim.world import SimWorld

GAP = 0.06  # m between the base's front and the receptacle's edge


def _standoffs(world, r, local):
    """Base poses facing the receptacle from each side, nearest side first, inside the bounds."""
    L, D, _ = r.size
    yaw = math.radians(r.pose[2])
    c, s = math.cos(yaw), math.sin(yaw)
    half = world.built.robot.body_half_extents[0]
    (x0, y0), (x1, y1) = world.spec.bounds
    options = []
    for dist, normal, along in (
        (L / 2 - local[0], (1, 0), (0, local[1])),
        (L / 2 + local[0], (-1, 0), (0, local[1])),
        (D / 2 - local[1], (0, 1), (local[0], 0)),
        (D / 2 + local[1], (0, -1), (local[0], 0)),
    ):
        edge = np.array(along, float) + np.array(normal) * (np.array([L / 2, D / 2]) * np.abs(normal))
        base_local = edge + np.array(normal) * (half + GAP)
        bx = r.pose[0] + c * base_local[0] - s * base_local[1]
        by = r.pose[1] + s * base_local[0] + c * base_local[1]
        heading = math.atan2(-(s * normal[0] + c * normal[1]), -(c * normal[0] - s * normal[1]))
        if x0 + 0.3 < bx < x1 - 0.3 and y0 + 0.3 < by < y1 - 0.3:
            options.append((dist, bx, by, heading))
    return sorted(options)


def _reach(world, target, iters=400):
    """Position-only damped least squares for gripper_tcp; returns the remaining error, m."""
    m, b = world.model, world.built
    d = mujoco.MjData(m)
    d.qpos[:] = world.data.qpos
    jnt = m.dof_jntid[b.arm_dof[:6]]
    lo, hi = m.jnt_range[jnt, 0], m.jnt_range[jnt, 1]
    jacp = np.zeros((3, m.nv))
    best = np.inf
    for q0 in ([0, 1.6, -1.2, 0, 0, 0], [0, 2.4, -1.0, -0.8, 0, 0], [0, 1.0, -0.6, 0.8, 0, 0]):
        q = np.array(q0, float)
        for _ in range(iters):
            d.qpos[b.arm_qpos[:6]] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err = target - d.xpos[b.tcp_body]
            if np.linalg.norm(err) < 0.005:
                break
            mujoco.mj_jacBody(m, d, jacp, None, b.tcp_body)
            J = jacp[:, b.arm_dof[:6]]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(3), err)
            dq *= min(1.0, 0.1 / max(np.abs(dq).max(), 1e-12))
            q = np.clip(q + dq, lo, hi)
        best = min(best, float(np.linalg.norm(err)))
        if best < 0.005:
            break
    return best


@pytest.mark.parametrize("name", BUILTIN_WORLDS)
def test_objects_on_receptacles_are_reachable_from_a_standoff(name):
    spec = load_world(name)
    world = SimWorld(spec)
    unreachable = []
    for obj in spec.objects:
        if obj.on is None:
            continue
        r = spec.receptacle(obj.on)
        pos, _ = world.built.object_home[obj.name]
        options = _standoffs(world, r, obj.at)
        assert options, f"{name}: no side of '{r.name}' has room for the base"
        _, bx, by, heading = options[0]
        world.data.qpos[world.built.base_qpos] = (bx, by, heading)
        mujoco.mj_forward(world.model, world.data)
        if _reach(world, pos + np.array([0, 0, 0.03])) > 0.01:
            unreachable.append(obj.name)
    assert not unreachable, f"{name}: out of the arm's reach: {unreachable}"
