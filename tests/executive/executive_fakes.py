"""Test doubles for the runner's unit tests: a kinematic robot on a SimClock and placeholder
skills that drive it. They stand in for the simulator and the skills only in tests; the
end-to-end tests (test_executive_e2e.py) use the real ones."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import py_trees
from py_trees.common import Status

from drivers import b1_model
from drivers.clock import SimClock
from perception.types import QueryResult, SemanticGrid
from skills.context import RobotContext


class FakeBase:
    def __init__(self) -> None:
        self.pose = np.array([0.0, 0.0, 0.0])
        self.cmd = (0.0, 0.0, 0.0)
        self.fault_text: str | None = None
        self.height = 0.0  # body height, m from nominal

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        self.cmd = (vx, vy, wz)

    def stop(self) -> None:
        self.cmd = (0.0, 0.0, 0.0)

    def commanded_velocity(self) -> tuple[float, float, float]:
        return self.cmd

    def set_body_height(self, dz: float) -> float:
        lo, hi = b1_model.BODY_HEIGHT_RANGE
        self.height = max(lo, min(hi, float(dz)))  # reached at once
        return self.height

    def body_height(self) -> float:
        return self.height

    def T_odom_base(self) -> np.ndarray:
        x, y, yaw = self.pose
        T = np.eye(4)
        T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        T[:2, 3] = [x, y]
        return T

    def fault(self) -> str | None:
        return self.fault_text

    def battery_soc(self) -> float | None:
        return 80.0

    def integrate(self, dt: float) -> None:
        vx, vy, wz = self.cmd
        yaw = self.pose[2]
        self.pose += [
            dt * (vx * math.cos(yaw) - vy * math.sin(yaw)),
            dt * (vx * math.sin(yaw) + vy * math.cos(yaw)),
            dt * wz,
        ]


class FakeArm:
    def __init__(self) -> None:
        self.holding = True

    def q(self) -> np.ndarray:
        return np.zeros(6)

    def follow(self, trajectory: Any) -> None:
        self.holding = False

    def is_moving(self) -> bool:
        return not self.holding

    def hold(self) -> None:
        self.holding = True

    def set_gripper(self, q: float) -> None:
        pass

    def gripper(self) -> tuple[float, float]:
        return (0.0, 0.0)

    def fault(self) -> str | None:
        return None


class FakePerception:
    def __init__(self) -> None:
        rng = np.random.default_rng(0)
        self.points = rng.uniform(-2, 2, size=(200, 3))

    def integrate(self, frame: Any) -> None:
        pass

    def query(self, positives: Any, negatives: Any = None) -> QueryResult:
        return QueryResult(
            self.points, np.clip(1.0 - np.linalg.norm(self.points[:, :2] - [1.5, 0.0], axis=1) / 3, 0, 1)
        )

    def locate(self, text: str, negatives: Any = None, eps: Any = None, min_samples: Any = None) -> list:
        return []

    def query_part(
        self, cluster: Any, part: str, negatives: Any = None, eps: float = 0.01, min_samples: Any = None
    ) -> list:
        return []

    def grid(self, affordances: Mapping[str, float] | None = None) -> SemanticGrid:
        occ = np.zeros((40, 40), bool)
        occ[10:12, 5:30] = True
        cost = np.where(occ, np.inf, 1.0).astype(np.float32)
        return SemanticGrid(-2.0, -2.0, 0.1, occ, np.ones_like(occ), np.zeros((40, 40, 4), np.float32), cost)

    def distance(self, points: Any, max_distance: Any = None) -> Any:
        return np.ones(len(points))

    def reset(self) -> None:
        pass


class FakeSession:
    """A kinematic base integrated in lock-step with a SimClock."""

    def __init__(self) -> None:
        self.clock = SimClock()
        self.base = FakeBase()
        self.ctx = RobotContext(
            base=self.base,
            arm=FakeArm(),
            head_camera=None,  # type: ignore[arg-type]
            perception=FakePerception(),
            clock=self.clock,
        )
        self.description = "fake kinematic robot"
        self.closed = False
        self.stopped_with: str | None = None

    def advance(self, dt: float) -> None:
        self.base.integrate(dt)
        self.clock.advance(dt)

    def safe_stop(self, reason: str) -> dict[str, Any]:
        self.ctx.stop_motion(reason)
        self.stopped_with = reason
        for _ in range(5):
            self.advance(0.02)
        return {"base_velocity": list(self.base.cmd)}

    def facts(self) -> dict[str, Any]:
        x, y, yaw = self.base.pose
        return {"base": f"x {x:.2f} y {y:.2f} yaw {yaw:.2f}"}

    def ground_truth(self) -> dict[str, Any] | None:
        return {"base_xy": self.base.pose[:2].tolist()}

    def close(self) -> None:
        self.closed = True


class Drive(py_trees.behaviour.Behaviour):
    """Placeholder step: drive forward at 0.5 m/s for `distance` m (from the fake odometry)."""

    def __init__(self, name: str, ctx: RobotContext, distance: float = 1.0, fail_with: str | None = None) -> None:
        super().__init__(name)
        self.ctx, self.distance, self.fail_with = ctx, distance, fail_with
        self.failure_reason: str | None = None

    def initialise(self) -> None:
        self.start = self.ctx.T_map_base()[:2, 3].copy()

    def update(self) -> Status:
        if self.fail_with:
            self.failure_reason = self.fail_with
            return Status.FAILURE
        if np.linalg.norm(self.ctx.T_map_base()[:2, 3] - self.start) >= self.distance:
            self.ctx.base.stop()
            return Status.SUCCESS
        self.ctx.base.set_velocity(0.5, 0.0, 0.0)
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.ctx.base.stop()


@dataclass
class DriveSteps:
    """make_step for the tree builder: every step drives `distance` m, `failing` steps fail."""

    distance: float = 1.0
    failing: dict[str, str] = field(default_factory=dict)

    def __call__(self, step: str, params: Mapping[str, Any], ctx: Any) -> py_trees.behaviour.Behaviour:
        return Drive(f"Drive:{step}", ctx, self.distance, self.failing.get(step))


class GradientCamera:
    """A head camera whose picture changes with every frame (a moving gradient), 64 x 48."""

    name = "head"

    def __init__(self) -> None:
        from drivers.camera import CameraIntrinsics

        self.intrinsics = CameraIntrinsics.from_hfov(64, 48, 60.0)
        self.n = 0

    def capture(self) -> Any:
        from drivers.camera import RGBDFrame

        self.n += 1
        rgb = np.zeros((48, 64, 3), np.uint8)
        rgb[..., 0] = (np.arange(64) * 4 + self.n * 7) % 256
        rgb[..., 2] = 200
        return RGBDFrame(
            rgb, np.ones((48, 64), np.float32), self.intrinsics, np.eye(4), float(self.n) * 0.1, f"f{self.n}"
        )


class LookingDrive(Drive):
    """The fake drive step, capturing a head frame each tick as the skills do, and writing the
    blackboard keys the skills write (a planned path, a goal, an object cluster)."""

    def update(self) -> Status:
        from skills.navigate_to import affordance_costs

        self.ctx.head_camera.capture()
        self.ctx.perception.locate("table")  # the run's own perception calls, as the skills make
        self.ctx.perception.locate("mug")
        self.ctx.perception.grid(affordance_costs(["lawn"], 100.0))
        _write_plans(self.ctx)
        return super().update()


def _write_plans(ctx: Any) -> None:
    from perception.types import Cluster
    from skills import keys

    storage = py_trees.blackboard.Blackboard.storage
    x = float(ctx.T_map_base()[0, 3])
    if keys.BASE_PATH not in storage:
        storage[keys.BASE_PATH] = np.array([[x, 0.0], [x + 1.0, 0.0], [x + 2.0, 0.5]])
        goal = np.eye(4)
        goal[:2, 3] = [x + 2.0, 0.5]
        storage[keys.BASE_GOAL] = goal
    lo, hi = np.array([1.2, -0.2, 0.0]), np.array([1.6, 0.2, 0.4])
    storage[keys.OBJECT_CLUSTER] = Cluster((lo + hi) / 2, hi - lo, lo, hi, 5, 0.8, "mug", np.zeros((5, 3)))


def looking_steps(distance: float = 0.5, failing: Mapping[str, str] | None = None):  # type: ignore[no-untyped-def]
    """make_step: LookingDrive for every step; `failing` steps fail with their reason."""
    failing = dict(failing or {})

    def make(step: str, params: Mapping[str, Any], ctx: Any) -> py_trees.behaviour.Behaviour:
        return LookingDrive(f"Drive:{step}", ctx, distance, failing.get(step))

    return make
