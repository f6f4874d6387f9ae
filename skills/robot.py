"""The narrow view of the base and arm drivers that skills use.

Skills talk to `BaseHandle` and `ArmHandle`, never to a driver's internals, so a driver's API can
grow without touching every skill, and a test can hand in any object with these methods.
`B1Handle` and `Z1Handle` (skills/hardware.py) adapt the project's `B1Base` and `Z1Arm`.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray


class BaseHandle(Protocol):
    """The quadruped base as skills see it. Frame `odom`; velocities in `base_link`."""

    def ready(self) -> bool:
        """True once the driver has the robot's state (skills wait for it before acting)."""
        ...

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        """Walk at body velocity (m/s, m/s, rad/s); the driver clamps to the B1's ranges."""
        ...

    def stop(self) -> None:
        """Zero velocity now (the next control frame carries it); a standing posture stays."""
        ...

    def commanded_velocity(self) -> tuple[float, float, float]:
        """The velocity the driver is sending now, after clamping and watchdog."""
        ...

    def set_body_height(self, dz: float) -> float:
        """Stand still with the body `dz` m above (below, negative) its nominal standing height;
        the driver clamps to the B1's range. Walking returns it to nominal. Returns what is
        commanded, m."""
        ...

    def body_height(self) -> float:
        """The body's reported height, m from its nominal standing height."""
        ...

    def T_odom_base(self) -> NDArray[np.float64]:
        """Current pose, 4x4."""
        ...

    def fault(self) -> str | None:
        """Why the base cannot be commanded (stale state, damping, ...), or None."""
        ...

    def battery_soc(self) -> float | None:
        """Battery state of charge, %; None if not reported."""
        ...


class ArmHandle(Protocol):
    """The Z1 arm and gripper as skills see them. Joint space, rad."""

    def ready(self) -> bool:
        """True once the driver has the arm's state."""
        ...

    def q(self) -> NDArray[np.float64]:
        """Joints 1..6, rad."""
        ...

    def follow(self, trajectory: Any) -> None:
        """Start streaming a `drivers.messages.JointTrajectory` (q, qd samples at 500 Hz)."""
        ...

    def is_moving(self) -> bool:
        """True while a trajectory is being streamed."""
        ...

    def hold(self) -> None:
        """Abandon any trajectory and hold the current joint positions."""
        ...

    def set_gripper(self, q: float) -> None:
        """Gripper target, rad in [-pi/2, 0] (negative is open)."""
        ...

    def gripper(self) -> tuple[float, float]:
        """Gripper (position rad, load N m) as reported by the arm."""
        ...

    def fault(self) -> str | None:
        """Motor error, disconnection, over-temperature, stale state; or None."""
        ...
