"""Adapters from the project's drivers (`B1Base`, `Z1Arm`) to the skills' handles.

The drivers run their own control cycles (a thread on hardware, the lock-step stepper in
simulation); these adapters only read their latest state and call their command methods.
A command refused because the driver holds a fault is not an error here: the driver is already
sending its stop/hold frame, and `fault()` reports why, which the skill or guard turns into a
failure with that reason.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from drivers import b1_model
from drivers.codecs.b1 import B1Mode
from drivers.messages import DriverFaultError, JointTrajectory
from drivers.transforms import se2


class B1Handle:
    """`skills.robot.BaseHandle` over a `drivers.b1.B1Base`."""

    def __init__(self, base: Any) -> None:
        self.driver = base

    def ready(self) -> bool:
        """True once the driver holds a decoded state (the first reply has arrived)."""
        return self.driver.state is not None

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        try:
            self.driver.set_velocity(vx, vy, wz)
        except DriverFaultError:
            pass  # the driver stops itself; fault() says why

    def stop(self) -> None:
        # A force-stand is already still, and walking (even at zero speed) would drop a raised
        # body under an arm that works over a table.
        if self.driver.fault is None and self.driver.commanded_mode != B1Mode.FORCE_STAND:
            self.set_velocity(0.0, 0.0, 0.0)

    def set_body_height(self, dz: float) -> float:
        try:
            return float(self.driver.set_body_pose(body_height=dz)[0])
        except DriverFaultError:
            return self.body_height()  # the driver stops itself; fault() says why

    def body_height(self) -> float:
        state = self.driver.state
        return 0.0 if state is None else float(state.body_height) - b1_model.STAND_HEIGHT

    def commanded_velocity(self) -> tuple[float, float, float]:
        cmd = self.driver.last_command
        if cmd is None:
            return (0.0, 0.0, 0.0)
        return (float(cmd.velocity[0]), float(cmd.velocity[1]), float(cmd.yaw_speed))

    def T_odom_base(self) -> NDArray[np.float64]:
        state = self.driver.state
        if state is None:
            return np.eye(4)
        # base_link sits at the reported standing height (m above the floor), which puts the
        # arm mount, and so every arm target computed in `map`, at the right height
        return se2(state.x, state.y, state.yaw, z=state.body_height)

    def fault(self) -> str | None:
        fault = self.driver.fault
        return None if fault is None else str(fault)

    def battery_soc(self) -> float | None:
        state = self.driver.state
        return None if state is None else float(state.soc)


class Z1Handle:
    """`skills.robot.ArmHandle` over a `drivers.z1.Z1Arm`."""

    def __init__(self, arm: Any) -> None:
        self.driver = arm

    def ready(self) -> bool:
        """True once the driver holds a decoded state (the first reply has arrived)."""
        return self.driver.state is not None

    def q(self) -> NDArray[np.float64]:
        state = self.driver.state
        return np.zeros(6) if state is None else np.asarray(state.q, dtype=np.float64).copy()

    def follow(self, trajectory: JointTrajectory) -> None:
        self.driver.follow(trajectory)

    def is_moving(self) -> bool:
        return bool(self.driver.following)

    def hold(self) -> None:
        try:
            self.driver.stop()
        except DriverFaultError:
            pass  # already holding on the fault

    def set_gripper(self, q: float) -> None:
        self.driver.set_gripper(q)

    def gripper(self) -> tuple[float, float]:
        state = self.driver.state
        if state is None:
            return (0.0, 0.0)
        return (float(state.gripper_q), float(state.gripper_tau))

    def fault(self) -> str | None:
        fault = self.driver.fault
        return None if fault is None else str(fault)
