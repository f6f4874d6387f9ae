"""Small in-process doubles of the base, arm, camera and perception for infrastructure tests.

The skills' own tests run on the simulated robot (executive.testing); these doubles test the
lifecycle machinery (worker, guards, recoveries, registry) without physics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from drivers import b1_model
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
        self.height = self.height_target = 0.0  # body height, m from nominal
        self.body_stuck = False
        self.body_ceiling = float("inf")  # a table top over the body stops it rising past this

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        self.cmd = (vx, vy, wz)
        self.commands.append(self.cmd)
        self.height_target = 0.0  # the B1 walks at its nominal height

    def stop(self) -> None:
        self.cmd = (0.0, 0.0, 0.0)  # a standing posture stays, as B1Handle.stop keeps it
        self.commands.append(self.cmd)

    def commanded_velocity(self) -> tuple[float, float, float]:
        return self.cmd

    def set_body_height(self, dz: float) -> float:
        lo, hi = b1_model.BODY_HEIGHT_RANGE
        self.height_target = max(lo, min(hi, float(dz)))
        return self.height_target

    def body_height(self) -> float:
        return self.height

    def T_odom_base(self) -> np.ndarray:
        return se2(self.x, self.y, self.yaw, z=self.height)  # base_link rises with the body

    def fault(self) -> str | None:
        return self.fault_reason

    def battery_soc(self) -> float | None:
        return self.soc

    def advance(self, dt: float) -> None:
        if not self.body_stuck:  # the B1 moves its body at BODY_HEIGHT_RATE
            step = b1_model.BODY_HEIGHT_RATE * dt
            self.height += max(-step, min(step, self.height_target - self.height))
            self.height = min(self.height, self.body_ceiling)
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
            frame_id=f"{self.name}-{self.count}",
            camera=self.name,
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

    def query(self, positives, negatives=None):
        """An empty map: nothing answers anything."""
        from perception.types import QueryResult

        if self.down:
            raise PerceptionUnavailable("fake service down")
        return QueryResult(np.zeros((0, 3)), np.zeros(0))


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


# -- planners, perception with content, an arm that moves ---------------------------------------

from drivers.messages import JointTrajectory  # noqa: E402
from motion.base_goal import StandoffGoal  # noqa: E402
from motion.grasp import GraspPlan  # noqa: E402
from perception.types import Cluster, SemanticGrid  # noqa: E402


def cluster_at(x: float, y: float, z: float, size: float = 0.4, label: str = "thing", score: float = 0.9) -> Cluster:
    c = np.array([x, y, z])
    h = np.full(3, size / 2)
    pts = c + np.random.default_rng(0).uniform(-h, h, (50, 3))
    return Cluster(c, 2 * h, c - h, c + h, 50, score, label, pts)


def line_trajectory(q0: np.ndarray, q1: np.ndarray, duration: float = 1.0) -> JointTrajectory:
    t = np.linspace(0.0, duration, 11)
    q = q0[None, :] + (q1 - q0)[None, :] * (t / duration)[:, None]
    return JointTrajectory(t, q, np.tile((q1 - q0) / duration, (11, 1)))


class MovingArm(FakeArm):
    """Follows a trajectory in time; the gripper closes onto an object of `object_width` rad."""

    def __init__(self) -> None:
        super().__init__()
        self._t = 0.0
        self.object_q: float | None = None  # where the jaws stop on the object (rad), None: nothing
        self.slips = False

    def follow(self, trajectory) -> None:
        self.trajectory = trajectory
        self._t = 0.0

    def set_gripper(self, q: float) -> None:
        self.gripper_q = q
        if q > -0.05 and self.object_q is not None and not self.slips:
            self.gripper_q, self.gripper_tau = self.object_q, 1.0
        else:
            self.gripper_tau = 0.0

    def advance(self, dt: float) -> None:
        if self.trajectory is None:
            return
        self._t += dt
        t, q = self.trajectory.times, self.trajectory.q
        if self._t >= t[-1]:
            self._q = q[-1].copy()
            self.trajectory = None
        else:
            self._q = np.array([np.interp(self._t, t, q[:, k]) for k in range(6)])


class FakeFollower:
    """Straight line to the goal; "blocked" while a lethal cell lies on it; then turns to yaw."""

    def __init__(self, goal_xy, goal_yaw) -> None:
        self.goal = np.asarray(goal_xy, dtype=float)
        self.goal_yaw = goal_yaw
        self.path = None
        self._grid = None

    def update(self, grid, pose):
        x, y, yaw = pose
        replanned = grid is not self._grid
        if replanned:
            self._grid = grid
            line = np.linspace((x, y), self.goal, 30)
            lethal = False
            for px, py in line:
                i, j = grid.cell_of(px, py)
                if 0 <= i < grid.shape[0] and 0 <= j < grid.shape[1] and not np.isfinite(grid.cost[i, j]):
                    lethal = True
            self.path = None if lethal else type("P", (), {"points": line})()
        if self.path is None:
            return 0.0, 0.0, 0.0, "blocked", replanned
        d = self.goal - (x, y)
        if np.hypot(*d) < 0.1:
            if self.goal_yaw is None or abs(math.remainder(self.goal_yaw - yaw, math.tau)) < 0.05:
                return 0.0, 0.0, 0.0, "arrived", replanned
            err = math.remainder(self.goal_yaw - yaw, math.tau)
            return 0.0, 0.0, float(np.clip(2 * err, -0.6, 0.6)), "turning", replanned
        err = math.remainder(math.atan2(d[1], d[0]) - yaw, math.tau)
        return (0.5 if abs(err) < 0.5 else 0.0), 0.0, float(np.clip(2 * err, -0.75, 0.75)), "following", replanned


class FakePlanners:
    """Straight-line base paths through a grid check; linear joint-space arm moves."""

    def __init__(self, frontiers: list[tuple[float, float]] | None = None) -> None:
        self.frontiers = list(frontiers or [])
        self.homes: list[tuple[float, float] | None] = []
        self.calls: list[str] = []
        self.arm_reachable = True

    def follower(self, goal_xy, goal_yaw):
        self.calls.append("follower")
        return FakeFollower(goal_xy, goal_yaw)

    def standoff_pose(self, grid, cluster, robot_xy, standoff, cancel):
        c = cluster.centroid[:2]
        d = np.asarray(robot_xy) - c
        d = d / (np.linalg.norm(d) or 1.0)
        p = c + d * (standoff + cluster.extent[0] / 2)
        return StandoffGoal(float(p[0]), float(p[1]), float(math.atan2(-d[1], -d[0])), target=cluster.centroid.copy())

    def reachable(self, T_map_base, point):
        return bool(np.linalg.norm(np.asarray(point)[:2] - T_map_base[:2, 3]) < 1.0)

    def next_frontier(self, grid, robot_xy, exclude, cancel, home=None):
        """The first of the scene's frontiers not within 0.5 m of one visited or abandoned
        (`exclude`), as motion's frontier search skips them; `home` is kept in `homes`."""
        self.homes.append(home)
        for x, y in self.frontiers:
            if all(math.hypot(x - ex, y - ey) >= 0.5 for ex, ey in exclude):
                return (x, y, 0.0)
        return None

    def _move(self, q0, seed: float):
        self.calls.append("arm")
        if not self.arm_reachable:
            return None
        return line_trajectory(np.asarray(q0), np.full(6, seed))

    def arm_to_pose(self, T_map_base, q0, T, gripper, cancel):
        return self._move(q0, 0.3)

    def arm_line(self, T_map_base, q0, T, gripper, cancel):
        return self._move(q0, float(T[2, 3]))

    def arm_look_at(self, T_map_base, q0, point, distance, elevation, azimuth, cancel):
        return self._move(q0, azimuth)

    def arm_to_joints(self, T_map_base, q0, q_goal, cancel):
        self.calls.append("arm")
        return line_trajectory(np.asarray(q0), np.asarray(q_goal, dtype=float))

    def arm_point_camera(self, T_map_base, q0, position, point, cancel):
        return self._move(q0, 0.5)

    def grasp_reachable(self, T_map_base, q0, plan, cancel):
        return None if self.arm_reachable else "out of reach"

    def grasp_standoff(self, grid, plan, robot_xy, standoff, cancel):
        return None

    def grasp_plan(self, part, obj, T_map_base, q0, cancel, approach=None):
        T = np.eye(4)
        T[:3, 3] = part.centroid
        pre, lift = T.copy(), T.copy()
        pre[0, 3] -= 0.1
        lift[2, 3] += 0.1
        return GraspPlan(
            approach=np.array([1.0, 0, 0]),
            T_map_pregrasp=pre,
            T_map_grasp=T,
            T_map_lift=lift,
            push_distance=0.1,
            gripper_open=-1.2,
            gripper_close=0.0,
            part_thickness=0.02,
        )


class ScenePerception(FakePerception):
    """Clusters by text that become visible after `visible_after` integrated frames."""

    def __init__(self) -> None:
        super().__init__()
        self.clusters: dict[str, tuple[Cluster, int]] = {}
        self.parts: dict[str, Cluster] = {}
        self.lethal_cells: set[tuple[int, int]] = set()
        self.hints: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.obstacles: list = []

    def add(self, text: str, cluster: Cluster, visible_after: int = 0) -> None:
        self.clusters[text] = (cluster, visible_after)

    def locate(self, text, negatives=None, eps=None, min_samples=None):
        if self.down:
            raise PerceptionUnavailable("fake service down")
        if text in self.clusters and len(self.frames) > self.clusters[text][1]:
            return [self.clusters[text][0]]
        return []

    def query(self, positives, negatives=None):
        """Relevance of the map's points: the weak hints (`hints[text]`: (N, 3) points and
        (N,) scores), else nothing."""
        from perception.types import QueryResult

        points, scores = self.hints.get(positives[0], (np.zeros((0, 3)), np.zeros(0)))
        return QueryResult(np.asarray(points, dtype=float), np.asarray(scores, dtype=float))

    def distance(self, points, max_distance=None):
        """Distance to the nearest of `obstacles` ((N, 3) points; none: infinitely far)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if not len(self.obstacles):
            return np.full(len(pts), np.inf)
        return np.min(np.linalg.norm(pts[:, None, :] - np.asarray(self.obstacles)[None], axis=2), axis=1)

    def query_part(self, cluster, part, negatives=None, eps=0.01, min_samples=None):
        return [self.parts[part]] if part in self.parts else []

    def grid(self, affordances=None):
        shape = (100, 100)
        cost = np.ones(shape, np.float32)
        for i, j in self.lethal_cells:
            cost[i, j] = np.inf
        return SemanticGrid(
            -5.0, -5.0, 0.1, cost == np.inf, np.ones(shape, bool), np.zeros((*shape, 1), np.float32), cost
        )


def scene_context(frontiers=None):
    ctx, clock, events = fake_context()
    ctx.perception = ScenePerception()  # type: ignore[assignment]
    ctx.planners = FakePlanners(frontiers)
    ctx.arm = MovingArm()  # type: ignore[assignment]
    ctx.wrist_camera = ArmWristCamera(ctx)  # type: ignore[assignment]
    return ctx, clock, events


def run_scene(behaviour, ctx, clock, seconds: float, dt: float = 0.1):
    from py_trees.common import Status

    for _ in range(int(round(seconds / dt))):
        behaviour.tick_once()
        ctx.base.advance(dt)
        ctx.arm.advance(dt)
        clock.advance(dt)
        if behaviour.status != Status.RUNNING:
            break
    return behaviour.status


# -- a wrist camera on the arm, and what it sees near the jaws ----------------------------------

#: The wrist camera's optical frame in the TCP frame, as mounted (drivers.b1_model: under the
#: fixed jaw, looking along the fingers): optical x = -y, y = -z, z = +x of the TCP.
T_TCP_WRIST = np.array([[0.0, 0.0, 1.0, -0.05], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, -0.04], [0.0, 0.0, 0.0, 1.0]])
WRIST_K = CameraIntrinsics.from_hfov(160, 120, 87.0)


def box_surface(centre, half, step: float = 0.0005) -> np.ndarray:
    """(N, 3) points on the surface of an axis-aligned box (centre, half sizes; m) every `step`."""
    c, h = np.asarray(centre, dtype=float), np.asarray(half, dtype=float)
    out = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        ua = np.arange(-h[a], h[a] + 1e-12, step)
        ub = np.arange(-h[b], h[b] + 1e-12, step)
        A, B = np.meshgrid(ua, ub, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((A.size, 3))
            p[:, a], p[:, b], p[:, axis] = A.ravel(), B.ravel(), sign * h[axis]
            out.append(p + c)
    return np.vstack(out)


def splat_frame(points_map, T_map_cam, k: CameraIntrinsics = WRIST_K, background: float = 0.0, stamp: float = 0.0):
    """A depth frame of `points_map` ((N, 3), dense enough to cover the pixels) seen from
    `T_map_cam` (optical), nearest point per pixel, 7 cm minimum range like the wrist camera's;
    pixels seeing none read `background` m (0: invalid)."""
    T = np.asarray(T_map_cam, dtype=float)
    p = (np.asarray(points_map, dtype=float) - T[:3, 3]) @ T[:3, :3]
    p = p[p[:, 2] >= 0.07]
    u = np.round(k.fx * p[:, 0] / p[:, 2] + k.cx).astype(int)
    v = np.round(k.fy * p[:, 1] / p[:, 2] + k.cy).astype(int)
    ok = (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height)
    depth = np.full((k.height, k.width), np.inf)
    np.minimum.at(depth, (v[ok], u[ok]), p[ok, 2])
    depth[np.isinf(depth)] = background
    return RGBDFrame(
        rgb=np.zeros((k.height, k.width, 3), np.uint8),
        depth=depth.astype(np.float32),
        intrinsics=k,
        T_world_cam=T,
        stamp=stamp,
        frame_id="wrist-splat",
        camera="wrist",
    )


#: A held part as the fakes show it, in the TCP frame: a bar across the jaws (z) that sticks out
#: 2 cm beside them on either side (y) and reaches 1 cm past the finger tips (x).
HELD_BAR = ((0.02, 0.0, 0.005), (0.02, 0.0375, 0.009))


class ArmWristCamera:
    """The wrist camera riding on the fake arm: its pose from the base, the mount and the arm's
    forward kinematics; it shows `HELD_BAR` in the jaws while `arm.object_q` says they closed
    on something (and it did not slip), and only far background otherwise."""

    name = "wrist"
    intrinsics = WRIST_K

    def __init__(self, ctx: RobotContext) -> None:
        from motion.z1_kinematics import Z1Kinematics

        self.ctx = ctx
        self.kin = Z1Kinematics()
        self.shows_part = True
        self.count = 0

    def capture(self) -> RGBDFrame:
        self.count += 1
        ctx = self.ctx
        T_map_tcp = ctx.T_map_base() @ ctx.T_base_arm @ self.kin.fk(ctx.arm.q())
        arm = ctx.arm
        holding = getattr(arm, "object_q", None) is not None and not getattr(arm, "slips", False)
        holding = holding and abs(arm.gripper()[1]) > 0 and self.shows_part
        points = np.zeros((0, 3))
        if holding:
            local = box_surface(*HELD_BAR)
            points = local @ T_map_tcp[:3, :3].T + T_map_tcp[:3, 3]
        return splat_frame(points, T_map_tcp @ T_TCP_WRIST, background=1.5, stamp=ctx.clock.now())
