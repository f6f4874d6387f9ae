"""Stand-ins for the auxiliary motors: a GO-M8010-6 on RS-485 and an MIT-mode CAN actuator.

Each answers its driver in the real wire format, one reply per command, with a kinematic
motor: with stiffness the output moves toward the target at no more than `max_velocity`; with
only damping it follows the commanded velocity; the reported torque is the PD law's output.
Faults: `error` (GO-M8010-6 error code), `temperature`, `silent` (no replies).
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.clock import Clock
from drivers.codecs import CodecError, mit
from drivers.codecs import gom8010 as go
from drivers.transport import Transport


@dataclass
class MotorFaults:
    silent: bool = False
    error: int = 0
    temperature: int = 35


class _KinematicMotor:
    """Rotor- or output-side kinematic joint driven by a PD target."""

    def __init__(self, max_velocity: float) -> None:
        self.q = 0.0
        self.dq = 0.0
        self.tau = 0.0
        self.max_velocity = max_velocity

    def update(self, q_t: float, dq_t: float, tau_ff: float, kp: float, kd: float, dt: float) -> None:
        self.tau = kp * (q_t - self.q) + kd * (dq_t - self.dq) + tau_ff
        if dt <= 0:
            return
        if kp > 0:
            step = max(min(q_t - self.q, self.max_velocity * dt), -self.max_velocity * dt)
        elif kd > 0:
            step = max(min(dq_t, self.max_velocity), -self.max_velocity) * dt
        else:
            step = 0.0
        self.dq = step / dt
        self.q += step


class GoM8010StandIn:
    """A GO-M8010-6 answering 17-byte commands with 16-byte replies (rotor side)."""

    def __init__(
        self, transport: Transport, clock: Clock, motor_id: int = 0, max_rotor_velocity: float = 190.0
    ) -> None:
        self.transport = transport
        self.clock = clock
        self.motor_id = motor_id
        self.faults = MotorFaults()
        self.motor = _KinematicMotor(max_rotor_velocity)
        self.last_command: go.GoCommand | None = None
        self.rejected = 0
        self._last_time: float | None = None

    def step(self) -> None:
        now = self.clock.now()
        dt = 0.0 if self._last_time is None else now - self._last_time
        self._last_time = now
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                cmd = go.decode_command(frame)
            except CodecError:
                self.rejected += 1
                continue
            if cmd.motor_id not in (self.motor_id, go.BROADCAST_ID):
                continue
            self.last_command = cmd
            if cmd.motor_id == go.BROADCAST_ID or self.faults.silent:
                continue
            self.transport.send(go.encode_reply(self._reply()))
        cmd = self.last_command
        if cmd is not None and cmd.status == go.MotorStatusMode.FOC:
            self.motor.update(cmd.q, cmd.dq, cmd.tau, cmd.kp, cmd.kd, dt)

    def _reply(self) -> go.GoReply:
        m = self.motor
        tau = max(min(m.tau, 127.0), -127.0)
        return go.GoReply(
            self.motor_id, go.MotorStatusMode.FOC, tau, m.dq, m.q, self.faults.temperature, self.faults.error, 0
        )

    def close(self) -> None:
        self.transport.close()


class MitMotorStandIn:
    """An MIT-mode actuator: special frames switch motor mode; each command gets a reply."""

    def __init__(self, transport: Transport, clock: Clock, motor_id: int = 1, ranges: mit.MitRanges | None = None,
                 max_velocity: float = 30.0) -> None:  # fmt: skip
        self.transport = transport
        self.clock = clock
        self.motor_id = motor_id
        self.ranges = ranges or mit.MitRanges()
        self.faults = MotorFaults()
        self.motor = _KinematicMotor(max_velocity)
        self.enabled = False
        self.last_command: mit.MitCommand | None = None
        self._last_time: float | None = None

    def step(self) -> None:
        now = self.clock.now()
        dt = 0.0 if self._last_time is None else now - self._last_time
        self._last_time = now
        while (frame := self.transport.receive(0.0)) is not None:
            if frame == mit.ENTER_MOTOR_MODE:
                self.enabled = True
            elif frame == mit.EXIT_MOTOR_MODE:
                self.enabled = False
                self.last_command = None
            elif frame == mit.SET_ZERO:
                self.motor.q = 0.0
            else:
                try:
                    cmd = mit.decode_command(frame, self.ranges)
                except CodecError:
                    continue
                if self.enabled:
                    self.last_command = cmd
            if self.enabled and not self.faults.silent:
                m = self.motor
                self.transport.send(mit.encode_reply(mit.MitReply(self.motor_id, m.q, m.dq, m.tau), self.ranges))
        cmd = self.last_command
        if self.enabled and cmd is not None:
            self.motor.update(cmd.position, cmd.velocity, cmd.torque, cmd.kp, cmd.kd, dt)

    def close(self) -> None:
        self.transport.close()
