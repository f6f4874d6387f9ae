"""Kinematic default plants: the cheapest physics that satisfies `sim.plant`'s protocols.

Used by the controller stand-ins when no MuJoCo world is attached (`geff hw sim`, driver tests,
benchmarks). They do exactly what they are told: the base integrates the commanded body-frame
velocity; the arm reaches each commanded position at the next `advance` (the controller
stand-in already limits velocity, which is the only dynamics the drivers need to see).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


class KinematicBasePlant:
    """A planar body integrating body-frame velocity in `odom` (exact for constant twist); its
    height is whatever was last commanded."""

    def __init__(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        self._pose = [float(x), float(y), float(yaw)]
        self._cmd = (0.0, 0.0, 0.0)
        self._height = 0.0

    def command_body_height(self, dz: float) -> None:
        self._height = float(dz)  # the controller stand-in already rate-limits it

    def body_height(self) -> float:
        return self._height

    def command_velocity(self, vx: float, vy: float, wz: float) -> None:
        self._cmd = (float(vx), float(vy), float(wz))

    def pose(self) -> tuple[float, float, float]:
        return (self._pose[0], self._pose[1], self._pose[2])

    def velocity(self) -> tuple[float, float, float]:
        return self._cmd

    def advance(self, dt: float) -> None:
        if dt <= 0:
            return
        vx, vy, wz = self._cmd
        x, y, yaw = self._pose
        dyaw = wz * dt
        # SE(2) exponential: integrates a constant twist exactly, so odometry closes a circle.
        if abs(dyaw) < 1e-9:
            dx_b, dy_b = vx * dt, vy * dt
        else:
            s, c = math.sin(dyaw), math.cos(dyaw)
            dx_b = (vx * s - vy * (1 - c)) / wz
            dy_b = (vx * (1 - c) + vy * s) / wz
        cy, sy = math.cos(yaw), math.sin(yaw)
        self._pose = [
            x + cy * dx_b - sy * dy_b,
            y + sy * dx_b + cy * dy_b,
            math.atan2(math.sin(yaw + dyaw), math.cos(yaw + dyaw)),
        ]


class KinematicArmPlant:
    """Six joints + gripper that reach their commanded positions at each `advance`.

    `gripper_load` (N m) is reported as the gripper's torque while the gripper is closed past
    `grasp_closed_rad`, standing in for an object between the fingers.
    """

    def __init__(
        self, q0: NDArray[np.floating] | None = None, gripper_load: float = 0.0, grasp_closed_rad: float = -0.05
    ) -> None:
        q = np.zeros(7) if q0 is None else np.asarray(q0, dtype=np.float64).copy()
        if q.shape != (7,):
            raise ValueError(f"KinematicArmPlant: q0 must have 7 values (6 joints + gripper), got {q.shape}")
        self._q = q
        self._dq = np.zeros(7)
        self._target = q.copy()
        self._target_dq = np.zeros(7)
        self.gripper_load = gripper_load
        self.grasp_closed_rad = grasp_closed_rad

    def command_joints(self, q: NDArray[np.float64], dq: NDArray[np.float64], gripper: float) -> None:
        self._target[:6] = np.asarray(q, dtype=np.float64)[:6]
        self._target_dq[:6] = np.asarray(dq, dtype=np.float64)[:6]
        self._target[6] = float(gripper)

    def joint_positions(self) -> NDArray[np.float64]:
        return self._q.copy()

    def joint_velocities(self) -> NDArray[np.float64]:
        return self._dq.copy()

    def joint_torques(self) -> NDArray[np.float64]:
        tau = np.zeros(7)
        if self._q[6] > self.grasp_closed_rad:
            tau[6] = self.gripper_load
        return tau

    def advance(self, dt: float) -> None:
        if dt <= 0:
            return
        self._dq = (self._target - self._q) / dt
        self._q = self._target.copy()
