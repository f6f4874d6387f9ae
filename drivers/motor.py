"""Motor-bus drivers for auxiliary actuators: a Unitree GO-M8010-6 over RS-485 and an
MIT-mode actuator over CAN.

Same shape as the arm and base drivers: `Driver(transport, clock, config)`, `step()` = one
cycle (read replies, watchdogs, send one command), `start()`/`close()`, `fault`, `safe_stop()`.
Commands are output-side (after the gearbox) in SI units; the GO-M8010-6 driver converts to the
rotor-side values its wire format carries. On a fault, a stale command or `safe_stop()` the
motor is put into pure damping (zero stiffness, zero torque), the usual safe state of a
back-drivable actuator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from drivers.clock import Clock
from drivers.codecs import CodecError, mit
from drivers.codecs import gom8010 as go
from drivers.control_loop import DriverCore
from drivers.messages import FaultKind, LimitError
from drivers.transport import Transport

Range = tuple[float, float]


@dataclass(frozen=True)
class MotorCommand:
    """Output-side targets: q rad, dq rad/s, tau N m, kp N m/rad, kd N m s/rad."""

    q: float = 0.0
    dq: float = 0.0
    tau: float = 0.0
    kp: float = 0.0
    kd: float = 0.0


@dataclass(frozen=True)
class MotorState:
    """Output-side measurement at `stamp` (s): q rad, dq rad/s, tau N m, temperature degC, error code."""

    stamp: float
    q: float
    dq: float
    tau: float
    temperature: int = 0
    error: int = 0


def _check_command(name: str, cmd: MotorCommand, q_limits: Range, max_velocity: float, max_torque: float,
                   max_kp: float, max_kd: float) -> None:  # fmt: skip
    for field_name in ("q", "dq", "tau", "kp", "kd"):
        v = getattr(cmd, field_name)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise LimitError(f"{name}.command: {field_name} must be a finite number, got {v!r}")
    if not q_limits[0] <= cmd.q <= q_limits[1]:
        raise LimitError(f"{name}.command: q = {cmd.q} rad outside {q_limits}")
    if abs(cmd.dq) > max_velocity:
        raise LimitError(f"{name}.command: |dq| = {abs(cmd.dq)} rad/s exceeds {max_velocity}")
    if abs(cmd.tau) > max_torque:
        raise LimitError(f"{name}.command: |tau| = {abs(cmd.tau)} N m exceeds {max_torque}")
    if not 0 <= cmd.kp <= max_kp or not 0 <= cmd.kd <= max_kd:
        raise LimitError(
            f"{name}.command: kp {cmd.kp} must be in [0, {max_kp:.4g}] and kd {cmd.kd} in [0, {max_kd:.4g}]"
        )


# ============================================================================== GO-M8010-6


@dataclass(frozen=True)
class GoM8010Config:
    """GO-M8010-6 settings. The motor answers each command within 20 ms; `state_timeout_s`
    without a valid reply is a fault. Limits are output side (max torque 23.7 N m and speed
    30 rad/s from the datasheet; narrow them for the mechanism)."""

    motor_id: int = 0
    gear_ratio: float = 6.33
    rate_hz: float = 500.0
    state_timeout_s: float = 0.05
    command_timeout_s: float = 0.2
    q_limits: Range = (-math.inf, math.inf)
    max_velocity: float = 30.0
    max_torque: float = 23.7
    max_temperature_c: int = 90
    damping_kd: float = 0.5
    name: str = "gom8010"

    def __post_init__(self) -> None:
        if not 0 <= self.motor_id <= 15:
            raise ValueError(f"GoM8010Config.motor_id: {self.motor_id} outside 0..15 (15 = broadcast)")
        if not self.gear_ratio > 0:
            raise ValueError(f"GoM8010Config.gear_ratio: must be > 0, got {self.gear_ratio}")


class GoM8010Motor(DriverCore):
    """One GO-M8010-6 on an RS-485 bus (a `SerialTransport` receiving 16-byte replies)."""

    def __init__(self, transport: Transport, clock: Clock, config: GoM8010Config | None = None) -> None:
        self.config = config or GoM8010Config()
        super().__init__(transport, clock, self.config.rate_hz, f"{self.config.name}[{self.config.motor_id}]")
        self._cmd: MotorCommand | None = None
        self._cmd_time: float | None = None
        self._state: MotorState | None = None
        self._state_time: float | None = None
        self._watch_from: float | None = None
        self.last_command: go.GoCommand | None = None

    @property
    def state(self) -> MotorState | None:
        return self._state

    def command(self, q: float = 0.0, dq: float = 0.0, tau: float = 0.0, kp: float = 0.0, kd: float = 0.0) -> None:
        """Output-side PD + feed-forward target; refresh faster than `command_timeout_s`."""
        cfg, g = self.config, self.config.gear_ratio
        cmd = MotorCommand(q, dq, tau, kp, kd)
        _check_command(
            self.name, cmd, cfg.q_limits, cfg.max_velocity, cfg.max_torque, go.GAIN_MAX * g * g, go.GAIN_MAX * g * g
        )
        with self._lock:
            self._check_fault()
            self._cmd, self._cmd_time = cmd, self.clock.now()

    def _rotor(self, cmd: MotorCommand | None) -> go.GoCommand:
        cfg, g = self.config, self.config.gear_ratio
        if cmd is None:  # damping: the safe state
            return go.GoCommand(cfg.motor_id, go.MotorStatusMode.FOC, 0.0, 0.0, 0.0, 0.0, cfg.damping_kd / (g * g))
        return go.GoCommand(
            cfg.motor_id, go.MotorStatusMode.FOC, cmd.tau / g, cmd.dq * g, cmd.q * g, cmd.kp / (g * g), cmd.kd / (g * g)
        )

    def _cycle(self) -> None:
        now = self.clock.now()
        cfg = self.config
        if self._watch_from is None:
            self._watch_from = now
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                reply = go.decode_reply(frame)
            except CodecError:
                self.stats.frames_rejected += 1
                continue
            if reply.motor_id != cfg.motor_id:
                continue  # another motor on the same bus
            g = cfg.gear_ratio
            self._state = MotorState(now, reply.q / g, reply.dq / g, reply.tau * g, reply.temperature, reply.error)
            self._state_time = now
            self.stats.states_received += 1
            if reply.error == go.MotorFault.OVERHEAT or reply.temperature > cfg.max_temperature_c:
                self._raise_fault(
                    FaultKind.OVER_TEMPERATURE, f"temperature {reply.temperature} degC, error {reply.error}"
                )
            elif reply.error != go.MotorFault.OK:
                name = (
                    go.MotorFault(reply.error).name
                    if reply.error in go.MotorFault._value2member_map_
                    else str(reply.error)
                )
                self._raise_fault(FaultKind.MOTOR_ERROR, f"motor error {name}")
        if cfg.motor_id != go.BROADCAST_ID:
            reference = max(t for t in (self._state_time, self._watch_from) if t is not None)
            if now - reference > cfg.state_timeout_s:
                self.stats.state_timeouts += 1 if self._fault is None else 0
                self._raise_fault(FaultKind.STATE_TIMEOUT, f"no valid reply for {(now - reference) * 1000:.0f} ms")
        cmd = self._cmd
        if cmd is not None and self._cmd_time is not None and now - self._cmd_time > cfg.command_timeout_s:
            self.stats.command_timeouts += 1
            self._cmd = cmd = None
        if self._fault is not None:
            self._cmd = cmd = None
        self._send(self._rotor(cmd))

    def _send(self, cmd: go.GoCommand) -> None:
        self.transport.send(go.encode_command(cmd))
        self.stats.frames_sent += 1
        self.last_command = cmd

    def _send_stop(self) -> None:
        self._cmd = None
        self._send(self._rotor(None))

    def _on_fault_cleared(self) -> None:
        self._watch_from = self.clock.now()


# ============================================================================== MIT mode over CAN


@dataclass(frozen=True)
class MitConfig:
    """MIT-mode actuator settings; `ranges` must match the motor's firmware."""

    motor_id: int = 1
    ranges: mit.MitRanges = field(default_factory=mit.MitRanges)
    rate_hz: float = 500.0
    state_timeout_s: float = 0.05
    command_timeout_s: float = 0.2
    q_limits: Range | None = None  # default: the encodable position range
    damping_kd: float = 1.0
    name: str = "mit"


class MitMotor(DriverCore):
    """One MIT-mode actuator (a `CanTransport` sending with the motor's id). Call `enable()` to
    enter motor mode; replies are matched by the motor id in their first byte."""

    def __init__(self, transport: Transport, clock: Clock, config: MitConfig | None = None) -> None:
        self.config = config or MitConfig()
        super().__init__(transport, clock, self.config.rate_hz, f"{self.config.name}[{self.config.motor_id}]")
        r = self.config.ranges
        self._q_limits = self.config.q_limits or (-r.p_max, r.p_max)
        self._enabled = False
        self._pending: list[bytes] = []
        self._cmd: mit.MitCommand | None = None
        self._cmd_time: float | None = None
        self._state: MotorState | None = None
        self._state_time: float | None = None
        self._watch_from: float | None = None
        self.last_frame: bytes | None = None

    @property
    def state(self) -> MotorState | None:
        return self._state

    @property
    def enabled(self) -> bool:
        return self._enabled

    def enable(self) -> None:
        """Enter motor mode (sent next cycle); the motor then holds damping until commanded."""
        with self._lock:
            self._check_fault()
            self._pending.append(mit.ENTER_MOTOR_MODE)
            self._enabled = True
            self._watch_from = self.clock.now()

    def disable(self) -> None:
        """Exit motor mode (sent next cycle)."""
        with self._lock:
            self._pending.append(mit.EXIT_MOTOR_MODE)
            self._enabled = False
            self._cmd = None

    def set_zero(self) -> None:
        """Make the current position the zero (sent next cycle)."""
        with self._lock:
            self._check_fault()
            self._pending.append(mit.SET_ZERO)

    def command(self, q: float = 0.0, dq: float = 0.0, tau: float = 0.0, kp: float = 0.0, kd: float = 0.0) -> None:
        """Position rad, velocity rad/s, torque N m, gains; outside the ranges -> LimitError."""
        r = self.config.ranges
        _check_command(
            self.name, MotorCommand(q, dq, tau, kp, kd), self._q_limits, r.v_max, r.t_max, r.kp_max, r.kd_max
        )
        with self._lock:
            self._check_fault()
            if not self._enabled:
                raise LimitError(f"{self.name}.command: motor mode not enabled (call enable())")
            self._cmd, self._cmd_time = mit.MitCommand(q, dq, kp, kd, tau), self.clock.now()

    def _cycle(self) -> None:
        now = self.clock.now()
        cfg = self.config
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                reply = mit.decode_reply(frame, cfg.ranges)
            except CodecError:
                self.stats.frames_rejected += 1
                continue
            if reply.motor_id != cfg.motor_id:
                continue
            self._state = MotorState(now, reply.position, reply.velocity, reply.torque)
            self._state_time = now
            self.stats.states_received += 1
        if self._enabled and self._watch_from is not None:
            reference = max(t for t in (self._state_time, self._watch_from) if t is not None)
            if now - reference > cfg.state_timeout_s:
                self.stats.state_timeouts += 1 if self._fault is None else 0
                self._raise_fault(FaultKind.STATE_TIMEOUT, f"no reply for {(now - reference) * 1000:.0f} ms")
        if self._cmd is not None and self._cmd_time is not None and now - self._cmd_time > cfg.command_timeout_s:
            self.stats.command_timeouts += 1
            self._cmd = None
        if self._fault is not None:
            self._cmd = None
        if self._pending:
            self._send(self._pending.pop(0))
        elif self._enabled:
            self._send(mit.encode_command(self._cmd or self._damping(), cfg.ranges))

    def _damping(self) -> mit.MitCommand:
        return mit.MitCommand(0.0, 0.0, 0.0, min(self.config.damping_kd, self.config.ranges.kd_max), 0.0)

    def _send(self, frame: bytes) -> None:
        self.transport.send(frame)
        self.stats.frames_sent += 1
        self.last_frame = frame

    def _send_stop(self) -> None:
        self._cmd = None
        if self._enabled:
            self._send(mit.encode_command(self._damping(), self.config.ranges))

    def _on_fault_cleared(self) -> None:
        self._watch_from = self.clock.now()

    def close(self, stop_frames: int = 1) -> None:
        """Damping, then exit motor mode, then close the bus."""
        if self._closed:
            return
        if self._loop is not None:
            self._loop.stop()
        with self._lock:
            try:
                self._send_stop()
                if self._enabled:
                    self._send(mit.EXIT_MOTOR_MODE)
                    self._enabled = False
            except Exception:
                pass
        super().close(stop_frames=0)
