"""MuJoCo plants: the `sim/plant.py` protocols backed by a `SimWorld`.

The controller stand-ins call these; the world steps the physics, so `advance()` is a no-op.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sim.world import SimWorld


class MujocoBasePlant:
    """The B1 body in MuJoCo: velocity command in, pose (`odom` = world) and velocity out."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world

    def command_velocity(self, vx: float, vy: float, wz: float) -> None:
        self.world.command_base(float(vx), float(vy), float(wz))

    def pose(self) -> tuple[float, float, float]:
        return self.world.base_pose()

    def velocity(self) -> tuple[float, float, float]:
        return self.world.base_velocity()

    def command_body_height(self, dz: float) -> None:
        self.world.command_body_height(float(dz))

    def body_height(self) -> float:
        return self.world.body_height()

    def advance(self, dt: float) -> None:
        return None


class MujocoArmPlant:
    """The Z1 in MuJoCo: position targets in, joint state (6 joints + gripper) out."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world

    def command_joints(self, q: NDArray[np.float64], dq: NDArray[np.float64], gripper: float) -> None:
        target = np.empty(7)
        target[:6] = np.asarray(q, dtype=np.float64).reshape(6)
        target[6] = float(gripper)
        self.world.command_arm(target)

    def joint_positions(self) -> NDArray[np.float64]:
        return self.world.arm_q()

    def joint_velocities(self) -> NDArray[np.float64]:
        return self.world.arm_dq()

    def joint_torques(self) -> NDArray[np.float64]:
        return self.world.arm_tau()

    def advance(self, dt: float) -> None:
        return None
