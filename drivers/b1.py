"""`B1Base`: the Unitree B1 quadruped through its high-level UDP interface.

One `step()` = one 2 ms control cycle: decode every waiting HighState, run the watchdogs, send
the latest HighCmd. Velocities and poses are clamped to the B1's published ranges here, in the
driver, so nothing above can exceed them. Frames: body frame `base_link` (x forward, y left),
odometry in the robot's `odom` frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from drivers import b1_model
from drivers.clock import Clock
from drivers.codecs import CodecError, last_frame_memo, message_builder
from drivers.codecs.b1 import (
    HEAD_ACCELEROMETER,
    HEAD_GYROSCOPE,
    HEAD_QUATERNION,
    HEAD_RPY,
    TAIL_BODY_HEIGHT,
    TAIL_FOOT_FORCE,
    TAIL_FOOT_RAISE_HEIGHT,
    TAIL_GAIT_TYPE,
    TAIL_MODE,
    TAIL_POSITION,
    TAIL_PROGRESS,
    TAIL_VELOCITY,
    TAIL_YAW_SPEED,
    B1Mode,
    GaitType,
    HighCmd,
    HighState,
    SpeedLevel,
    decode_high_state,
    encode_high_cmd,
    unpack_high_state,
)
from drivers.control_loop import DriverCore
from drivers.messages import B1State, FaultKind, LimitError, ModeError, VelocityCommand
from drivers.transport import Transport

Range = tuple[float, float]
F = tuple[float, ...]

HIGH_LEVEL_ADDRESS = ("192.168.123.220", 8082)
"""Where the B1's high-level controller listens (UDP)."""
LOCAL_PORT = 8090
"""The local port the vendor examples bind."""


@dataclass(frozen=True)
class B1Limits:
    """Command ranges from the B1 SDK: m/s, rad/s, m (height deltas from nominal), rad."""

    vx: Range = (-0.8, 1.2)
    vy: Range = (-0.25, 0.25)
    wz: Range = (-0.75, 0.75)
    body_height: Range = b1_model.BODY_HEIGHT_RANGE
    foot_raise_height: Range = (-0.10, 0.15)
    roll: Range = (-0.3, 0.3)
    pitch: Range = (-0.3, 0.3)
    yaw: Range = (-0.6, 0.6)

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "wz", "body_height", "foot_raise_height", "roll", "pitch", "yaw"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= 0.0 <= hi):
                raise ValueError(f"B1Limits.{name}: need finite lo <= 0 <= hi, got {(lo, hi)}")


@dataclass(frozen=True)
class B1Plausible:
    """What a HighState may report before the driver calls the frame corrupt or forged: the
    B1's physical envelope with a wide margin (m, m/s, rad, rad/s, m/s^2, %).

    The CRC is public, so any sender can make a valid frame; these bounds catch impossible
    content (NaN, inf, a robot at 10 km/s) whoever sent it."""

    position: float = 1.0e5  # |odometry x, y, z| (m): a long day's walk, far from float32 trouble
    velocity: float = 5.0  # |forward, side, up| (the B1 walks at most 1.8 m/s)
    yaw_speed: float = 20.0
    body_height: Range = (0.0, 1.5)
    angle: float = 3.2  # |roll, pitch, yaw| (rad, +-pi with float32 round-off)
    gyroscope: float = 50.0
    accelerometer: float = 200.0
    quaternion: float = 1.5  # |any component|
    foot_raise_height: float = 1.0


@dataclass(frozen=True)
class B1Config:
    """Driver settings. Timeouts in s; `stop_frames_on_close` stop frames are sent by close().

    The HighState has no frame counter, so a state frame that repeats the previous one byte
    for byte does not refresh the state: after `state_timeout_s` of repeats the state is stale
    (a live B1's IMU noise changes every frame)."""

    rate_hz: float = 500.0
    command_timeout_s: float = 0.2
    state_timeout_s: float = 0.1
    limits: B1Limits = field(default_factory=B1Limits)
    plausible: B1Plausible = field(default_factory=B1Plausible)
    gait_type: int = GaitType.TROT
    speed_level: int = SpeedLevel.LOW
    stop_frames_on_close: int = 5
    name: str = "b1"


def _clamp(value: float, bounds: Range) -> float:
    return min(max(value, bounds[0]), bounds[1])


def _finite(what: str, **values: float) -> None:
    for name, v in values.items():
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise LimitError(f"B1Base.{what}: {name} must be a finite number, got {v!r}")


_MODES = frozenset(int(m) for m in B1Mode)


def plausible_high_state(msg: HighState, bounds: B1Plausible) -> str | None:
    """None if `msg` could come from a B1, else what is wrong with it (for the log)."""
    imu = msg.imu
    return _implausible(msg.mode, msg.position, msg.velocity, msg.yaw_speed, msg.body_height, msg.progress,
                        msg.foot_raise_height, imu.rpy, imu.quaternion, imu.gyroscope, imu.accelerometer,
                        msg.bms.soc, bounds)  # fmt: skip


def _implausible(mode: int, position: F, velocity: F, yaw_speed: float, body_height: float, progress: float,
                 foot_raise_height: float, rpy: F, quaternion: F, gyroscope: F, accelerometer: F, soc: int,
                 bounds: B1Plausible) -> str | None:  # fmt: skip
    """`plausible_high_state` on a frame's values. Runs on every state frame (500 Hz): one plain
    sum for finiteness, then the first failing bound, in the order the log names them."""
    if mode not in _MODES:
        return f"unknown mode {mode}"
    # One sum: any NaN or inf makes it non-finite; float32 wire values cannot overflow it.
    if not math.isfinite(sum(position) + sum(velocity) + yaw_speed + body_height + progress + foot_raise_height
                         + sum(rpy) + sum(quaternion) + sum(gyroscope) + sum(accelerometer)):  # fmt: skip
        return "non-finite value"
    # max(|v|) > bound as max(v) > bound or -min(v) > bound: NaN-free here, and no call per tuple.
    lim = bounds.position
    if max(position) > lim or -min(position) > lim:
        return "position out of range"
    lim = bounds.velocity
    if max(velocity) > lim or -min(velocity) > lim:
        return "velocity out of range"
    if abs(yaw_speed) > bounds.yaw_speed:
        return "yaw_speed out of range"
    if not bounds.body_height[0] <= body_height <= bounds.body_height[1]:
        return "body_height out of range"
    if abs(foot_raise_height) > bounds.foot_raise_height:
        return "foot_raise_height out of range"
    lim = bounds.angle
    if max(rpy) > lim or -min(rpy) > lim:
        return "rpy out of range"
    lim = bounds.quaternion
    if max(quaternion) > lim or -min(quaternion) > lim:
        return "quaternion out of range"
    lim = bounds.gyroscope
    if max(gyroscope) > lim or -min(gyroscope) > lim:
        return "gyroscope out of range"
    lim = bounds.accelerometer
    if max(accelerometer) > lim or -min(accelerometer) > lim:
        return "accelerometer out of range"
    if not 0 <= soc <= 100:
        return "soc out of range"
    return None


_build_b1_state = message_builder(B1State)  # built every cycle: skips the frozen __init__


def state_from_high_state(msg: HighState, stamp: float) -> B1State:
    """The driver-level view of a HighState frame."""
    imu = msg.imu
    return _build_b1_state(
        stamp, int(msg.mode), float(msg.position[0]), float(msg.position[1]), float(imu.rpy[2]),
        float(msg.velocity[0]), float(msg.velocity[1]), float(msg.yaw_speed), float(msg.body_height),
        int(msg.bms.soc), tuple(imu.rpy), tuple(imu.quaternion), tuple(imu.gyroscope), tuple(imu.accelerometer),
        tuple(msg.foot_force), int(msg.gait_type), float(msg.progress),
    )  # fmt: skip


def _state_from_values(head: tuple[Any, ...], tail: tuple[Any, ...], soc: int, stamp: float) -> B1State:
    """`state_from_high_state` on `unpack_high_state`'s values (the wire's floats and ints)."""
    position, velocity, rpy = tail[TAIL_POSITION], tail[TAIL_VELOCITY], head[HEAD_RPY]
    return _build_b1_state(
        stamp, tail[TAIL_MODE], position[0], position[1], rpy[2], velocity[0], velocity[1], tail[TAIL_YAW_SPEED],
        tail[TAIL_BODY_HEIGHT], soc, rpy, head[HEAD_QUATERNION], head[HEAD_GYROSCOPE], head[HEAD_ACCELEROMETER],
        tail[TAIL_FOOT_FORCE], tail[TAIL_GAIT_TYPE], tail[TAIL_PROGRESS],
    )  # fmt: skip


class B1Base(DriverCore):
    """The B1 base. Construct with a transport (UDP to 192.168.123.220:8082 on the robot), a clock
    and a `B1Config`; call `step()` in lock-step or `start()` for the 500 Hz thread.

    Command methods raise `DriverFaultError` while a fault is latched, `LimitError` on non-finite
    input. Velocity and pose requests outside the B1 ranges are clamped (see `VelocityCommand`).
    """

    def __init__(self, transport: Transport, clock: Clock, config: B1Config | None = None) -> None:
        self.config = config or B1Config()
        super().__init__(transport, clock, self.config.rate_hz, self.config.name)
        self._cmd = HighCmd(mode=B1Mode.IDLE, gait_type=self.config.gait_type, speed_level=self.config.speed_level)
        self._velocity_stamp: float | None = None
        self._velocity_stale = False
        self._state: B1State | None = None
        self._raw_frame: bytes | None = None  # the latest state frame with new content (`raw_state`)
        self._state_time: float | None = None
        self._last_frame: bytes | None = None  # the last accepted state frame, to spot repeats
        self._content_time: float | None = None  # when its content first arrived
        self._repeat_time: float | None = None  # when a valid frame (new or repeated) last arrived
        self.last_rejection: str | None = None  # why the latest implausible frame was refused
        self._first_step_time: float | None = None
        self.last_command: HighCmd | None = None
        self._decode = last_frame_memo(decode_high_state)  # for `raw_state`, on demand
        self._encoded: tuple[HighCmd | None, bytes] = (None, b"")  # the last command sent, encoded

    # ------------------------------------------------------------------ commands
    def set_velocity(self, vx: float, vy: float, wz: float) -> VelocityCommand:
        """Walk with body-frame velocity (m/s, m/s, rad/s), clamped to the B1 ranges, at the
        nominal body height (a `set_body_pose` height is left).

        Switches to WALK mode (refused with ModeError while commanded to lie down or damp: a
        lying robot is made to stand explicitly). Must be repeated faster than `command_timeout_s`, or the watchdog
        zeroes it. Returns what is actually commanded.
        """
        _finite("set_velocity", vx=vx, vy=vy, wz=wz)
        lim = self.config.limits
        out = VelocityCommand(_clamp(vx, lim.vx), _clamp(vy, lim.vy), _clamp(wz, lim.wz), (vx, vy, wz))
        with self._lock:
            self._check_fault()
            if self._cmd.mode in (B1Mode.STAND_DOWN, B1Mode.DAMPING):
                raise ModeError(f"{self.name}.set_velocity: the base is commanded {B1Mode(self._cmd.mode).name}; "
                                "stand_up() first")  # fmt: skip
            if out.clamped:
                self.stats.clamped += 1
            # The body walks at its nominal height: a raised or lowered body is a standing posture.
            self._cmd = replace(self._cmd, mode=B1Mode.WALK, gait_type=self.config.gait_type,
                                velocity=(out.vx, out.vy), yaw_speed=out.wz, body_height=0.0)  # fmt: skip
            self._velocity_stamp = self.clock.now()
            self._velocity_stale = False
        return out

    def set_body_pose(
        self, body_height: float = 0.0, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0
    ) -> tuple[float, float, float, float]:
        """Force-stand with a body height delta (m from 0.58 m) and euler angles (rad), clamped.
        Returns the commanded (body_height, roll, pitch, yaw)."""
        _finite("set_body_pose", body_height=body_height, roll=roll, pitch=pitch, yaw=yaw)
        lim = self.config.limits
        out = (
            _clamp(body_height, lim.body_height),
            _clamp(roll, lim.roll),
            _clamp(pitch, lim.pitch),
            _clamp(yaw, lim.yaw),
        )
        with self._lock:
            self._check_fault()
            if out != (body_height, roll, pitch, yaw):
                self.stats.clamped += 1
            self._cmd = replace(self._cmd, mode=B1Mode.FORCE_STAND, body_height=out[0], euler=out[1:],
                                velocity=(0.0, 0.0), yaw_speed=0.0)  # fmt: skip
        return out

    def set_mode(self, mode: B1Mode) -> None:
        """Switch mode with zero velocity (use the named helpers below)."""
        mode = B1Mode(mode)
        with self._lock:
            self._check_fault()
            self._cmd = replace(self._cmd, mode=mode, velocity=(0.0, 0.0), yaw_speed=0.0,
                                euler=(0.0, 0.0, 0.0) if mode != B1Mode.FORCE_STAND else self._cmd.euler)  # fmt: skip
            self._velocity_stamp = None

    def idle(self) -> None:
        """Default stand (mode 0)."""
        self.set_mode(B1Mode.IDLE)

    def walk(self) -> None:
        """Walk mode, standing still until `set_velocity`."""
        self.set_mode(B1Mode.WALK)

    def stand_up(self) -> None:
        self.set_mode(B1Mode.STAND_UP)

    def stand_down(self) -> None:
        self.set_mode(B1Mode.STAND_DOWN)

    def damping(self) -> None:
        """All joints damped: the robot sinks down. Only when lying or in an emergency."""
        self.set_mode(B1Mode.DAMPING)

    def recovery(self) -> None:
        """Recovery stand (get up after a fall)."""
        self.set_mode(B1Mode.RECOVERY)

    # ------------------------------------------------------------------ state
    @property
    def commanded_mode(self) -> B1Mode:
        return B1Mode(self._cmd.mode)

    @property
    def mode_reached(self) -> bool:
        """True once the reported mode equals the commanded one."""
        state = self._state
        return state is not None and state.mode == int(self._cmd.mode)

    @property
    def state(self) -> B1State | None:
        return self._state

    @property
    def raw_state(self) -> HighState | None:
        """The latest HighState exactly as decoded (every wire field). Decoded when asked: the
        cycle reads the frame's values without building the message."""
        frame = self._raw_frame
        return None if frame is None else self._decode(frame)

    def state_age(self) -> float:
        """Seconds since the latest valid state frame (inf before the first)."""
        if self._state_time is None:
            return math.inf
        return self.clock.now() - self._state_time

    @property
    def velocity_stale(self) -> bool:
        """True while the command watchdog holds the velocity at zero."""
        return self._velocity_stale

    # ------------------------------------------------------------------ cycle
    @property
    def frames_rejected(self) -> int:
        """Every state frame refused: by the transport (wrong size, wrong sender) and here
        (bad CRC, implausible content)."""
        return self.stats.frames_rejected + self.transport.counters.rejected

    def _read_states(self, now: float) -> None:
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                head, tail, soc = unpack_high_state(frame)
            except CodecError:
                self.stats.frames_rejected += 1
                continue
            problem = _implausible(tail[TAIL_MODE], tail[TAIL_POSITION], tail[TAIL_VELOCITY], tail[TAIL_YAW_SPEED],
                                   tail[TAIL_BODY_HEIGHT], tail[TAIL_PROGRESS], tail[TAIL_FOOT_RAISE_HEIGHT],
                                   head[HEAD_RPY], head[HEAD_QUATERNION], head[HEAD_GYROSCOPE],
                                   head[HEAD_ACCELEROMETER], soc, self.config.plausible)  # fmt: skip
            if problem is not None:
                # Counts as missing: the state watchdog keeps running from the last good frame.
                self.stats.frames_rejected += 1
                self.last_rejection = problem
                continue
            self.stats.states_received += 1
            self._repeat_time = now
            if frame != self._last_frame:
                self._last_frame, self._content_time = frame, now
                self._raw_frame = bytes(frame)
                self._state = _state_from_values(head, tail, soc, now)
            # A repeat is no news: the state ages from when its content first arrived.
            self._state_time = self._content_time

    def _watchdogs(self, now: float) -> None:
        cfg = self.config
        # Measured from the latest state, or from the first step / the last clear_fault() if later.
        candidates = [t for t in (self._state_time, self._first_step_time) if t is not None]
        reference = max(candidates) if candidates else None
        if reference is not None and now - reference > cfg.state_timeout_s and self._fault is None:
            self.stats.state_timeouts += 1
            age = "never received" if self._state_time is None else f"{(now - reference) * 1000:.0f} ms old"
            if self._repeat_time is not None and self._state_time is not None and self._repeat_time > self._state_time:
                age += " (frames still arrive, repeating it unchanged)"
            self._raise_fault(FaultKind.STATE_TIMEOUT, f"B1 state {age} (limit {cfg.state_timeout_s * 1000:.0f} ms)")
        if (
            self._velocity_stamp is not None
            and not self._velocity_stale
            and now - self._velocity_stamp > cfg.command_timeout_s
        ):
            self.stats.command_timeouts += 1
            self._velocity_stale = True
            self._cmd = replace(self._cmd, velocity=(0.0, 0.0), yaw_speed=0.0)

    def _stop_command(self) -> HighCmd:
        mode = B1Mode.IDLE if self._cmd.mode == B1Mode.WALK else self._cmd.mode
        return replace(self._cmd, mode=mode, velocity=(0.0, 0.0), yaw_speed=0.0)

    def _send(self, cmd: HighCmd) -> None:
        # A held command is the same frozen object cycle after cycle (every change makes a new one).
        last, data = self._encoded
        if cmd is not last:
            data = encode_high_cmd(cmd)
            self._encoded = (cmd, data)
        self.transport.send(data)
        self.stats.frames_sent += 1
        self.last_command = cmd

    def _cycle(self) -> None:
        now = self.clock.now()
        if self._first_step_time is None:
            self._first_step_time = now
        self._read_states(now)
        self._watchdogs(now)
        if self._fault is not None:
            self._cmd = self._stop_command()
            self._velocity_stamp = None
        self._send(self._cmd)

    def _send_stop(self) -> None:
        self._cmd = self._stop_command()
        self._velocity_stamp = None
        self._send(self._cmd)

    def _on_fault_cleared(self) -> None:
        # A cleared fault gets a fresh state timeout, measured from now.
        self._first_step_time = self.clock.now()

    def close(self, stop_frames: int | None = None) -> None:
        super().close(self.config.stop_frames_on_close if stop_frames is None else stop_frames)
