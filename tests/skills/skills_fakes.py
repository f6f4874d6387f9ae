"""Small in-process doubles of the base, arm, camera and perception for infrastructure tests.

The skills' own tests run on the simulated robot (executive.testing); these doubles test the
lifecycle machinery (worker, guards, recoveries, registry) without physics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from drivers.camera import CameraIntrinsics, RGBDFrame
from drivers.clock import SimClock
from drivers.transforms import se2
from perception.types import PerceptionUnavailable
from skills.context import RobotContext, SkillConfig
from skills.worker import Worker


class FakeBase:
    """Integrates the commanded velocity exactly; records every command."""

    def __init__(self) -> None:
        self.x = self.y = self.yaw = 0.0
        self.cmd = (0.0, 0.0, 0.0)
        self.commands: list[tuple[float, float, float]] = []
        self.fault_reason: str | None = None
        self.soc: float | None = 90.0
        self.blocked = False

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        self.cmd = (vx, vy, wz)
        self.commands.append(self.cmd)

    def stop(self) -> None:
        self.set_velocity(0.0, 0.0, 0.0)

    def commanded_velocity(self) -> tuple[float, float, float]:
        return self.cmd

    def T_odom_base(self) -> np.ndarray:
        return se2(self.x, self.y, self.yaw)

    def fault(self) -> str | None:
        return self.fault_reason

    def battery_soc(self) -> float | None:
        return self.soc

    def advance(self, dt: float) -> None:
        vx, vy, wz = self.cmd
        if not self.blocked:
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            self.x += (c * vx - s * vy) * dt
            self.y += (s * vx + c * vy) * dt
        self.yaw += wz * dt


class FakeArm:
    def __init__(self) -> None:
        self._q = np.zeros(6)
        self.trajectory: Any = None
        self.gripper_q = 0.0
        self.gripper_tau = 0.0
        self.fault_reason: str | None = None
        self.holds = 0

    def q(self) -> np.ndarray:
        return self._q.copy()

    def follow(self, trajectory: Any) -> None:
        self.trajectory = trajectory

    def is_moving(self) -> bool:
        return self.trajectory is not None

    def hold(self) -> None:
        self.trajectory = None
        self.holds += 1

    def set_gripper(self, q: float) -> None:
        self.gripper_q = q

    def gripper(self) -> tuple[float, float]:
        return self.gripper_q, self.gripper_tau

    def fault(self) -> str | None:
        return self.fault_reason


class FakeCamera:
    name = "head"
    intrinsics = CameraIntrinsics.from_hfov(8, 6, 87.0)

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.count = 0

    def capture(self) -> RGBDFrame:
        self.count += 1
        return RGBDFrame(
            rgb=np.zeros((6, 8, 3), np.uint8),
            depth=np.ones((6, 8), np.float32),
            intrinsics=self.intrinsics,
            T_world_cam=np.eye(4),
            stamp=self.clock.now(),
            frame_id=f"head-{self.count}",
        )


class FakePerception:
    def __init__(self) -> None:
        self.frames: list[RGBDFrame] = []
        self.down = False

    def integrate(self, frame: RGBDFrame) -> None:
        if self.down:
            raise PerceptionUnavailable("fake service down")
        self.frames.append(frame)

    def locate(self, text: str, negatives: Any = None, eps: Any = None, min_samples: Any = None) -> list:
        if self.down:
            raise PerceptionUnavailable("fake service down")
        return []


def fake_context(deterministic: bool = True) -> tuple[RobotContext, SimClock, list[tuple[str, dict]]]:
    clock = SimClock()
    events: list[tuple[str, dict]] = []
    ctx = RobotContext(
        base=FakeBase(),
        arm=FakeArm(),
        head_camera=FakeCamera(clock),
        perception=FakePerception(),  # type: ignore[arg-type]
        clock=clock,
        log=lambda event, fields: events.append((event, dict(fields))),
        config=SkillConfig(),
        worker=Worker(deterministic=deterministic),
    )
    return ctx, clock, events


def run(behaviour, ctx: RobotContext, clock: SimClock, seconds: float, dt: float = 0.1):
    """Tick until not RUNNING or `seconds` of simulated time passed; returns the final status."""
    from py_trees.common import Status

    for _ in range(int(round(seconds / dt))):
        behaviour.tick_once()
        ctx.base.advance(dt)  # type: ignore[attr-defined]
        clock.advance(dt)
        if behaviour.status != Status.RUNNING:
            break
    return behaviour.status
