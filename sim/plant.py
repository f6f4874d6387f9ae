"""What the controller stand-ins drive: a kinematic default, or the MuJoCo robot.

The B1/Z1 controller stand-ins own the wire protocol, the hardware limits and the controller's
lag; a plant owns the physics. The stand-ins call a plant, and the lock-step stepper advances it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray


class BasePlant(Protocol):
    """The quadruped's body as a planar mover. World frame `odom`, body frame `base_link`."""

    def command_velocity(self, vx: float, vy: float, wz: float) -> None:
        """Body-frame velocity (m/s, m/s, rad/s) already limited and lagged by the controller."""
        ...

    def pose(self) -> tuple[float, float, float]:
        """(x m, y m, yaw rad) in `odom`."""
        ...

    def velocity(self) -> tuple[float, float, float]:
        """Body-frame (vx m/s, vy m/s, wz rad/s) as actually achieved (collisions included)."""
        ...

    def command_body_height(self, dz: float) -> None:
        """Body height target, m from the standing height, already limited and rate-limited."""
        ...

    def body_height(self) -> float:
        """The body's height as achieved, m from the standing height."""
        ...

    def advance(self, dt: float) -> None:
        """Integrate `dt` s. The MuJoCo plant makes this a no-op: the world steps physics."""
        ...


class ArmPlant(Protocol):
    """The Z1's six joints and gripper, position controlled."""

    def command_joints(self, q: NDArray[np.float64], dq: NDArray[np.float64], gripper: float) -> None:
        """Targets for joints 1..6 (rad, rad/s) and the gripper (rad, [-pi/2, 0], negative open)."""
        ...

    def joint_positions(self) -> NDArray[np.float64]:
        """Seven values: joints 1..6 then the gripper, rad."""
        ...

    def joint_velocities(self) -> NDArray[np.float64]:
        """Seven values, rad/s."""
        ...

    def joint_torques(self) -> NDArray[np.float64]:
        """Seven values, N m (estimated load; the gripper's shows whether something is held)."""
        ...

    def advance(self, dt: float) -> None:
        """Integrate `dt` s (no-op for the MuJoCo plant)."""
        ...
