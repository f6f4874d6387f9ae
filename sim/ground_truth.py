"""What the simulator knows and the robot does not: for tests, benchmarks and run reports only.

Skills never see this (they get drivers, cameras and perception); the executive's runner and the
tests read it to check outcomes from simulator state.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sim.world import Contact, Grasp, SimWorld


class GroundTruth:
    """A read-only view of a `SimWorld`. Poses are 4x4 `T_world_*`; planar poses (x m, y m, yaw rad)."""

    def __init__(self, world: SimWorld) -> None:
        self._world = world

    def object_names(self) -> list[str]:
        return sorted(self._world.built.object_body)

    def object_label(self, name: str) -> str:
        return self._world.built.objects[name].label

    def object_pose(self, name: str) -> NDArray[np.float64]:
        return self._world.object_pose(name)

    def object_present(self, name: str) -> bool:
        """False for a scene-change object before its time."""
        return self._world.object_present(name)

    def held(self) -> Grasp | None:
        """The object in the gripper and the parts the jaws touch, or None."""
        return self._world.grasp

    def base_pose(self) -> tuple[float, float, float]:
        return self._world.base_pose()

    def tcp_pose(self) -> NDArray[np.float64]:
        """T_world_tcp of the Z1's `gripper_tcp` frame."""
        return self._world.body_pose(self._world.built.tcp_body)

    def contacts(self) -> list[Contact]:
        """Every onset of contact between the robot (base or arm) and the world, in time order."""
        return list(self._world.contacts)

    def collided_with(self, robot_part: str = "base") -> set[str]:
        """Instances the base (or arm) has touched so far."""
        return {c.instance for c in self._world.contacts if c.robot_part == robot_part}

    def ground_under_robot(self) -> str:
        """The ground label (floor, lawn, road, carpet, ...) under the base's centre."""
        x, y, _ = self._world.base_pose()
        return self._world.spec.ground_label(x, y)

    def people(self) -> dict[str, tuple[float, float]]:
        """Where each person is now, (x, y) m."""
        return self._world.person_positions()

    def segment_instance(self, segment_id: int) -> str:
        """The instance name behind a segmentation id (e.g. 'red_mug')."""
        return self._world.built.segment_instances[segment_id]

    @property
    def time(self) -> float:
        return self._world.time
