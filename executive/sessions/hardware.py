"""`--robot ROBOT.yaml`: the real robot's addresses, ports and cameras, and its `Session`.

    name: b1-lab
    base:  {remote: 192.168.123.220:8082, local: 192.168.123.10:8090}  # B1 high-level UDP
    arm:   {remote: 127.0.0.1:8071}                                    # z1_controller UDP
    T_base_arm: {xyz: [0.2, 0.0, 0.1], rpy_deg: [0, 0, 0]}
    cameras:
      head:  {driver: realsense, serial: "123456", width: 640, height: 480, fps: 15,
              T_base_cam: {xyz: [0.35, 0, 0.25], rpy_deg: [-90, 0, -90]},
              intrinsics: {fx: 610, fy: 610, cx: 320, cy: 240}}      # optional: else from the device
      wrist: {driver: realsense, serial: "654321", mount: wrist, T_link_cam: {...}}
    perception: {connect: tcp/192.168.123.50:7447}                  # optional override
    realtime_priority: 80     # SCHED_FIFO for the drivers' 500 Hz threads where permitted (null: off)

The file is read with the same hostile-input-safe loader as missions and every problem is
reported as `file:line: field: message`. `local` is optional: without it the link binds the
interface that routes to `remote` (never every interface unless `local: 0.0.0.0:PORT` says so),
and each link accepts datagrams only from its `remote`. The session starts the drivers' own control threads on
the wall clock; nothing is commanded until the tree's first tick, and `safe_stop` stops the base
and holds the arm. Everything is opened before anything moves: a part that cannot be opened
(a camera SDK not installed, a port in use) fails the run with its reason and no motion.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Literal, Mapping

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from scipy.spatial.transform import Rotation

from executive.missions.loader import MissionError, MissionIssue, _message, _normalise_loc, format_field
from executive.missions.model import Mission
from executive.missions.safe_yaml import YamlInputError, load_located, read_regular_file


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _address(value: Any) -> Any:
    if isinstance(value, str):
        host, sep, port = value.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ValueError(f"expected HOST:PORT, got {value!r}")
        return (host, int(port))
    return value


class UdpEndpoint(_Strict):
    """A UDP link: where the device listens (`remote`) and the local bind address (None: the
    interface that reaches `remote`, any port)."""

    transport: Literal["udp"] = "udp"
    remote: tuple[str, int]
    local: tuple[str, int] | None = None

    _addresses = field_validator("remote", "local", mode="before")(_address)


class Pose(_Strict):
    """A rigid transform: translation (m) and roll-pitch-yaw (deg, extrinsic xyz)."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", self.rpy_deg, degrees=True).as_matrix()
        T[:3, 3] = self.xyz
        return T


class Intrinsics(_Strict):
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float


class CameraConfig(_Strict):
    """An RGB-D camera and where it sits (on the base, or on the arm's last link)."""

    driver: Literal["realsense"] = "realsense"
    serial: str | None = None
    width: int = Field(640, ge=16, le=4096)
    height: int = Field(480, ge=16, le=4096)
    fps: int = Field(15, ge=1, le=120)
    mount: Literal["base", "wrist"] = "base"
    T_base_cam: Pose | None = None
    T_link_cam: Pose | None = None
    intrinsics: Intrinsics | None = None


class RobotConfig(_Strict):
    """The robot's hardware configuration."""

    name: str = Field(min_length=1, max_length=80)
    base: UdpEndpoint
    arm: UdpEndpoint
    T_base_arm: Pose = Pose()
    cameras: dict[Literal["head", "wrist"], CameraConfig]
    perception: dict[str, Any] | None = None
    realtime_priority: int | None = Field(
        default=80,
        ge=1,
        le=99,
        description="SCHED_FIFO priority of the drivers' 500 Hz threads where permitted; null: ordinary scheduling",
    )

    @field_validator("cameras")
    @classmethod
    def _need_head(cls, value: dict[str, CameraConfig]) -> dict[str, CameraConfig]:
        if "head" not in value:
            raise ValueError("a head camera is required (the skills map and navigate with it)")
        return value


def load_robot_config(path: str | Path) -> RobotConfig:
    """Read and validate ROBOT.yaml; MissionError lists every problem as file:line: field: message."""
    source = str(path)
    try:
        located = load_located(read_regular_file(path))
    except YamlInputError as error:
        raise MissionError([MissionIssue(source, error.line or 1, "", error.message)]) from None
    try:
        return RobotConfig.model_validate(located.data)
    except ValidationError as error:
        issues = []
        for e in error.errors():
            loc = _normalise_loc(tuple(e["loc"]))
            message = str(e["msg"]).removeprefix("Value error, ")
            if e["type"] in ("extra_forbidden", "missing"):
                message = _message(e, loc) if e["type"] == "missing" else f"unknown key '{loc[-1]}'"
            issues.append(MissionIssue(source, located.line_of(loc), format_field(loc), message))
        raise MissionError(issues) from None


WRIST_LINK = "link06"  # the Z1's last link, which carries the wrist camera


def _open_camera(name: str, config: CameraConfig, pose: Callable[[], np.ndarray]) -> Any:
    """The camera driver for `config` (drivers.realsense), or RunError saying what is missing."""
    from executive.sessions.session import RunError

    try:
        from drivers.realsense import RealSenseCamera, RealSenseError
    except ImportError as error:
        raise RunError(f"cameras.{name}: the RealSense camera driver is not available ({error})") from None
    try:
        return RealSenseCamera(
            name=name, serial=config.serial, width=config.width, height=config.height, fps=config.fps, pose=pose
        )
    except RealSenseError as error:
        raise RunError(f"cameras.{name}: {error}") from None


def _camera_poses(config: RobotConfig, holder: dict[str, Any]) -> dict[str, Callable[[], np.ndarray]]:
    """T_map_cam at capture time for each camera, from the base's odometry (and the arm's joints
    for a wrist camera). `holder["ctx"]` is filled once the drivers are up."""
    poses: dict[str, Callable[[], np.ndarray]] = {}
    for name, cam in config.cameras.items():
        if cam.mount == "base":
            T_base_cam = (cam.T_base_cam or Pose()).matrix()
            poses[name] = lambda T=T_base_cam: holder["ctx"].T_map_base() @ T
        else:
            from motion.z1_kinematics import Z1Kinematics

            kinematics = Z1Kinematics(T_base_arm=config.T_base_arm.matrix())
            T_link_cam = (cam.T_link_cam or Pose()).matrix()
            poses[name] = lambda k=kinematics, T=T_link_cam: (
                holder["ctx"].T_map_base() @ k.fk_base(holder["ctx"].arm.q(), WRIST_LINK) @ T
            )
    return poses


class HardwareSession:
    """The real robot on the wall clock. Build with `HardwareSession.open(mission, path, log)`."""

    def __init__(self, config: RobotConfig, ctx: Any, drivers: list[Any], cameras: list[Any]) -> None:
        self.config = config
        self.ctx = ctx
        self._drivers = drivers
        self._cameras = cameras
        self.description = f"hardware: {config.name}"
        self._next_tick: float | None = None

    @classmethod
    def open(cls, mission: Mission, path: Path, log: Callable[[str, Mapping[str, Any]], None]) -> "HardwareSession":
        from executive.sessions.session import RunError

        try:
            config = load_robot_config(path)
        except MissionError as error:
            raise RunError("robot config is invalid:\n" + str(error)) from None
        opened: list[Any] = []
        try:
            return cls._open(mission, config, log, opened)
        except BaseException:
            for thing in reversed(opened):
                try:
                    thing.close()
                except Exception:
                    pass
            raise

    @classmethod
    def _open(cls, mission: Mission, config: RobotConfig, log: Any, opened: list[Any]) -> "HardwareSession":
        from executive.sessions.session import RunError

        holder: dict[str, Any] = {}
        poses = _camera_poses(config, holder)
        cameras = {}
        for name, cam in config.cameras.items():
            cameras[name] = _open_camera(name, cam, poses[name])
            opened.append(cameras[name])
        try:
            from drivers.b1 import B1Base
            from drivers.clock import WallClock
            from drivers.transport import UdpTransport
            from drivers.z1 import Z1Arm  # type: ignore[import-not-found]
            from perception.service import make_perception
            from skills.context import build_context, mission_config
        except ImportError as error:
            raise RunError(f"hardware support is incomplete: {error}") from None
        clock = WallClock()
        base_link = UdpTransport(bind=config.base.local, remote=config.base.remote)
        opened.append(base_link)
        arm_link = UdpTransport(bind=config.arm.local, remote=config.arm.remote)
        opened.append(arm_link)
        base = B1Base(base_link, clock)
        arm = Z1Arm(arm_link, clock)
        opened += [base, arm]
        perception_config = dict(mission.perception.model_dump(exclude_defaults=True))
        perception_config.update(config.perception or {})
        ctx = build_context(
            base.start(realtime_priority=config.realtime_priority),
            arm.start(realtime_priority=config.realtime_priority),
            cameras["head"],
            cameras.get("wrist"),
            make_perception(perception_config),
            clock,
            config.T_base_arm.matrix(),
            config=mission_config(mission.rate_hz, mission.battery_min),
            log=log,
            deterministic=False,
        )
        holder["ctx"] = ctx
        return cls(config, ctx, [base, arm], list(cameras.values()))

    def advance(self, dt: float) -> None:
        """Sleep until the next tick is due (ticks keep their rate; a late tick is not made up)."""
        clock = self.ctx.clock
        now = clock.now()
        self._next_tick = (self._next_tick or now) + dt
        if self._next_tick < now:
            self._next_tick = now
        clock.sleep(max(0.0, self._next_tick - now))

    def safe_stop(self, reason: str) -> dict[str, Any]:
        self.ctx.stop_motion(reason)
        for driver in self._drivers:
            stop = getattr(driver, "safe_stop", None)
            if callable(stop):
                stop(reason)
        clock = self.ctx.clock
        deadline = clock.now() + 2.0
        while clock.now() < deadline and any(abs(v) > 1e-3 for v in self.ctx.base.commanded_velocity()):
            clock.sleep(0.02)
        return {
            "base_velocity_command": [float(v) for v in self.ctx.base.commanded_velocity()],
            "arm_moving": bool(self.ctx.arm.is_moving()),
        }

    def facts(self) -> dict[str, Any]:
        T = self.ctx.T_map_base()
        soc = self.ctx.base.battery_soc()
        return {
            "base": f"x {T[0, 3]:.2f} m  y {T[1, 3]:.2f} m  yaw {math.degrees(math.atan2(T[1, 0], T[0, 0])):.0f}°",
            "battery": "-" if soc is None else f"{soc:.0f} %",
        }

    def ground_truth(self) -> dict[str, Any] | None:
        return None

    def close(self) -> None:
        self.ctx.worker.shutdown()
        for thing in [*self._drivers, *self._cameras]:
            try:
                thing.close()
            except Exception:
                pass
