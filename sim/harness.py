"""The simulated robot in lock-step: world physics, controller stand-ins, drivers, cameras, one clock.

    harness = SimHarness("kitchen", seed=0)
    harness.base.stand_up(); harness.base.set_velocity(0.3, 0.0, 0.0)   # drivers.b1.B1Base
    harness.step(1.0)                                                    # 1 s of simulated time
    frame = harness.head_camera.capture()                                # drivers.camera.RGBDFrame
    harness.ground_truth.base_pose()                                     # tests / reports only

Per 2 ms cycle, in this order: the `SimClock` advances; the B1 and Z1 drivers run one control
cycle each (decode state, watchdogs, send one command frame over an in-memory transport); the
controller stand-ins answer (limits, lag, then command the MuJoCo plants); the world steps the
physics (people walk, scene-change objects appear, grasps weld). Cameras render the world as it
is when `capture()` is called. Nothing here reads the wall clock, so the same world and seed give
the same states and frames.
"""

from __future__ import annotations

import math
from os import PathLike
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from drivers.b1 import B1Base, B1Config
from drivers.camera import CameraIntrinsics
from drivers.clock import SimClock
from drivers.transport import memory_pair
from drivers.z1 import Z1Arm, Z1Config
from sim.cameras import DEFAULT_HFOV_DEG, DepthNoise, RayCastCamera, head_camera, wrist_camera
from sim.catalog import DEFAULT_WORLD, load_world
from sim.ground_truth import GroundTruth
from sim.model_builder import Z1_PREFIX, RobotConfig
from sim.mujoco_plants import MujocoArmPlant, MujocoBasePlant
from sim.standins import B1ControllerConfig, B1HighLevelController, Z1Controller, Z1ControllerConfig
from sim.world import SimWorld
from sim.world_spec import WorldSpec

CYCLE_S = 0.002  # the drivers' control period (500 Hz, as on the robot)
PHYSICS_STEP_S = 0.002


class SimHarness:
    """One simulated robot in one world.

    world: a built-in name, `procedural:SEED`, a YAML path, or a `WorldSpec`.
    seed: seeds the camera noise (physics is deterministic by itself).
    image_size: (width, height) of both cameras, keeping the 87 deg horizontal field of view;
    or pass full `head_intrinsics` / `wrist_intrinsics`. `camera_noise=False` gives perfect depth.
    control_period: the drivers' and stand-ins' cycle, s (default 2 ms = the robot's 500 Hz);
    a multiple of the 2 ms physics step. Longer cycles trade fidelity of the control loop for
    speed (the drivers' Python codecs dominate the cost at 500 Hz).
    """

    def __init__(
        self,
        world: str | PathLike[str] | WorldSpec = DEFAULT_WORLD,
        seed: int = 0,
        image_size: tuple[int, int] | None = None,
        head_intrinsics: CameraIntrinsics | None = None,
        wrist_intrinsics: CameraIntrinsics | None = None,
        camera_noise: bool = True,
        robot: RobotConfig | None = None,
        b1_config: B1ControllerConfig | None = None,
        z1_config: Z1ControllerConfig | None = None,
        control_period: float = CYCLE_S,
    ) -> None:
        steps = round(control_period / PHYSICS_STEP_S)
        if steps < 1 or abs(steps * PHYSICS_STEP_S - control_period) > 1e-9:
            raise ValueError(
                f"SimHarness: control_period must be a multiple of {PHYSICS_STEP_S} s, got {control_period}"
            )
        self.control_period = float(control_period)
        spec = world if isinstance(world, WorldSpec) else load_world(str(world))
        self.seed = int(seed)
        self.clock = SimClock()
        self.world = SimWorld(spec, robot)
        self._link00 = self.world.model.body(Z1_PREFIX + "link00").id
        self._tcp_body = int(self.world.built.tcp_body)
        # MjData's pose arrays as views, taken once (each attribute read builds a new array).
        self._xmat, self._xpos = self.world.data.xmat, self.world.data.xpos
        self.ground_truth = GroundTruth(self.world)
        self.base_plant = MujocoBasePlant(self.world)
        self.arm_plant = MujocoArmPlant(self.world)

        base_end, b1_end = memory_pair()
        arm_end, z1_end = memory_pair()
        self.b1_controller = B1HighLevelController(b1_end, self.base_plant, self.clock, b1_config)
        z1_config = z1_config or Z1ControllerConfig(q_to_posture=self._tcp_posture)
        self.z1_controller = Z1Controller(z1_end, self.arm_plant, self.clock, z1_config)
        rate = 1.0 / self.control_period
        self.base = B1Base(base_end, self.clock, B1Config(rate_hz=rate))
        self.arm = Z1Arm(arm_end, self.clock, Z1Config(rate_hz=rate))

        if image_size is not None:
            w, h = image_size
            head_intrinsics = head_intrinsics or CameraIntrinsics.from_hfov(w, h, DEFAULT_HFOV_DEG)
            wrist_intrinsics = wrist_intrinsics or CameraIntrinsics.from_hfov(w, h, DEFAULT_HFOV_DEG)
        head_noise = None if camera_noise else DepthNoise.none()
        wrist_noise = None if camera_noise else DepthNoise.none(2.0)
        self.head_camera: RayCastCamera = head_camera(self.world, head_intrinsics, head_noise, self.seed, self.clock)
        self.wrist_camera: RayCastCamera = wrist_camera(
            self.world, wrist_intrinsics, wrist_noise, self.seed, self.clock
        )
        self._pending = 0.0
        self._closed = False
        # One cycle so both drivers hold a first state before anyone commands them.
        self._cycle()

    @property
    def T_base_arm(self) -> NDArray[np.float64]:
        """The Z1 mount: `link00` in `base_link`, 4x4."""
        return self.world.built.robot.T_base_arm.copy()

    @property
    def time(self) -> float:
        return self.clock.now()

    def _tcp_posture(self, q: NDArray[np.float64]) -> tuple[float, ...]:
        """The cartesian state the Z1 reports: gripper_tcp in link00 as (roll, pitch, yaw, x, y, z).

        Read from the physics state (the plant's q is the current one); called every cycle, so
        the few products it needs in plain Python on MuJoCo's body poses (numpy's per-call
        overhead dominates 3x3 work), rather than 4x4 inverses or scipy.
        """
        xmat, xpos, link, tcp = self._xmat, self._xpos, self._link00, self._tcp_body
        a = xmat[link].tolist()  # row-major R_world_link00
        t = xmat[tcp].tolist()  # row-major R_world_tcp
        o, e = xpos[link].tolist(), xpos[tcp].tolist()
        dx, dy, dz = e[0] - o[0], e[1] - o[1], e[2] - o[2]
        # (R_world_link00^T R_world_tcp)[i, j] = a[i] t[j] + a[3 + i] t[3 + j] + a[6 + i] t[6 + j]
        r00 = a[0] * t[0] + a[3] * t[3] + a[6] * t[6]
        r10 = a[1] * t[0] + a[4] * t[3] + a[7] * t[6]
        r20 = a[2] * t[0] + a[5] * t[3] + a[8] * t[6]
        r21 = a[2] * t[1] + a[5] * t[4] + a[8] * t[7]
        r22 = a[2] * t[2] + a[5] * t[5] + a[8] * t[8]
        roll = math.atan2(r21, r22)
        pitch = -math.asin(max(-1.0, min(1.0, r20)))
        yaw = math.atan2(r10, r00)
        p = [a[0] * dx + a[3] * dy + a[6] * dz, a[1] * dx + a[4] * dy + a[7] * dz, a[2] * dx + a[5] * dy + a[8] * dz]
        return (roll, pitch, yaw, p[0], p[1], p[2])

    # -- stepping --------------------------------------------------------------------------
    def _cycle(self) -> None:
        self.clock.advance(self.control_period)
        self.base.step()
        self.arm.step()
        self.b1_controller.step()
        self.z1_controller.step()
        self.world.step(self.control_period)

    def step(self, dt: float) -> None:
        """Advance `dt` s of simulated time in whole control cycles (a remainder carries over)."""
        if dt < 0:
            raise ValueError(f"SimHarness.step: dt must be >= 0, got {dt}")
        if self._closed:
            raise RuntimeError("SimHarness.step: the harness is closed")
        total = self._pending + dt
        n = int(total / self.control_period + 1e-9)
        self._pending = total - n * self.control_period
        for _ in range(n):
            self._cycle()

    def run_until(self, predicate: Callable[[], bool], timeout: float, check_every: float = 0.02) -> bool:
        """Step until `predicate()` holds (checked every `check_every` s) or `timeout` s pass."""
        deadline = self.clock.now() + timeout
        while not predicate():
            if self.clock.now() >= deadline - 1e-9:
                return False
            self.step(min(check_every, deadline - self.clock.now()))
        return True

    def state_digest(self) -> bytes:
        """Physics state plus driver-visible state, for determinism checks."""
        return self.world.state_digest() + np.array([self.clock.now()]).tobytes()

    def close(self) -> None:
        """Stop the drivers (stop frames go out), then drop the transports."""
        if self._closed:
            return
        self._closed = True
        for thing in (self.base, self.arm, self.b1_controller, self.z1_controller):
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing must reach every part
                pass

    def __enter__(self) -> "SimHarness":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
