"""Controller stand-ins: a simulated B1 high-level controller and a simulated `z1_controller`.

They answer the drivers over any transport in the real wire formats, own the hardware limits
and the controller's dynamics (the B1's first-order velocity lag, the Z1's velocity-limited
joint tracking), and drive a plant (`sim.plant.BasePlant` / `ArmPlant`: the kinematic defaults
in `sim.kinematic_plant`, or the MuJoCo robot).

Stable contract for the lock-step harness::

    controller = B1HighLevelController(transport, plant, clock, config)   # or Z1Controller
    controller.step()    # one cycle: read commands, update targets, plant.command_*(), send state

`step()` never advances the plant or the clock; the harness does, e.g. per 2 ms tick:
``clock.advance(dt); driver.step(); controller.step(); plant.advance(dt)``.
For `geff hw sim` the stand-in runs on its own thread over UDP: `start()` advances the plant
itself. Faults are injected through `controller.faults` (see `B1Faults`, `Z1Faults`).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from drivers import b1_model
from drivers.b1 import B1Limits
from drivers.clock import Clock, WallClock
from drivers.codecs import CodecError, all_finite, last_frame_memo, message_builder
from drivers.codecs import b1 as b1c
from drivers.codecs import z1 as z1c
from drivers.control_loop import ControlLoop
from drivers.transport import Address, Transport, UdpTransport
from drivers.z1 import clip_float
from drivers.z1_model import ARM_LOWER, ARM_MAX_VELOCITY, ARM_UPPER, GRIPPER_LOWER, GRIPPER_UPPER
from sim.kinematic_plant import KinematicArmPlant, KinematicBasePlant
from sim.plant import ArmPlant, BasePlant

NOMINAL_BODY_HEIGHT_M = b1_model.STAND_HEIGHT
_LEG_MOTORS = (b1c.MotorState(temperature=30),) * 20  # leg joints are not simulated by the stand-in
_build_imu = message_builder(b1c.ImuState)
_build_high_state = message_builder(b1c.HighState)
_ZERO4, _ZERO7, _ZERO12, _NO_REMOTE = (0.0,) * 4, (0.0,) * 7, (0.0,) * 12, bytes(40)


class _Threaded(abc.ABC):
    """Own-thread mode shared by both stand-ins: step + plant.advance at a fixed period."""

    plant: BasePlant | ArmPlant
    clock: Clock
    transport: Transport
    _loop: ControlLoop | None = None
    _last_advance: float | None = None

    @abc.abstractmethod
    def step(self) -> None:
        """One controller cycle (receive, apply, reply); never advances the plant."""

    def _threaded_cycle(self) -> None:
        now = self.clock.now()
        self.step()
        if self._last_advance is not None:
            self.plant.advance(now - self._last_advance)
        self._last_advance = now

    def start(self, period_s: float = 0.002):  # type: ignore[no-untyped-def]
        """Run on a thread (wall clock), advancing the plant itself. Returns self."""
        if self._loop is None:
            self._loop = ControlLoop(self._threaded_cycle, period_s, self.clock, name=type(self).__name__)
        self._loop.start()
        return self

    def close(self) -> None:
        if self._loop is not None:
            self._loop.stop()
            self._loop = None
        self.transport.close()

    def __enter__(self):  # type: ignore[no-untyped-def]
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ============================================================================== B1


@dataclass(frozen=True)
class B1ControllerConfig:
    """lag_s: first-order time constant of the velocity response (an assumption: the vendor
    publishes none). command_timeout_s: the controller zeroes velocity when commands stop."""

    limits: B1Limits = field(default_factory=B1Limits)
    lag_s: float = 0.1
    command_timeout_s: float = 0.25
    soc: int = 80
    foot_force_standing: int = 250
    encrypted_crc: bool = False


@dataclass
class B1Faults:
    """Injectable B1 faults. silent: no state frames (disconnection); frozen: state frames keep
    their content from the moment it was set (stale); ignore_commands: commands are dropped."""

    silent: bool = False
    frozen: bool = False
    ignore_commands: bool = False


def _b1_command_finite(cmd: b1c.HighCmd) -> bool:
    """Every float of a HighCmd is finite (a NaN velocity would poison the plant for good)."""
    return all_finite((cmd.foot_raise_height, cmd.body_height, *cmd.position, *cmd.euler, *cmd.velocity,
                       cmd.yaw_speed, *cmd.d_com_xy, *cmd.d_stand_foot_xy))  # fmt: skip


def _z1_command_finite(cmd: z1c.SendCmd) -> bool:
    """Every float of a SendCmd's payload is finite."""
    payload = cmd.payload
    if isinstance(payload, z1c.JointCmds):
        return all_finite([v for j in payload.joints for v in (j.t, j.w, j.pos, j.kp, j.kw)])
    if isinstance(payload, z1c.TrajCmd):
        return all_finite((*payload.posture0, *payload.posture1, payload.gripper_pos, payload.max_speed,
                           payload.stop_time))  # fmt: skip
    return True


class B1HighLevelController(_Threaded):
    """Answers HighCmd frames with HighState frames, one per `step()`.

    A command with a non-finite value is refused (counted in `commands_rejected`), as the real
    controller would be expected to. Each state frame carries a frame counter in `reserve`: it
    stands in for the sensor noise that makes a live B1's frames differ, so that the driver's
    repeated-frame staleness check sees a standing stand-in as alive and a frozen one as stale."""

    def __init__(
        self, transport: Transport, plant: BasePlant, clock: Clock, config: B1ControllerConfig | None = None
    ) -> None:
        self.transport = transport
        self.plant = plant
        self.clock = clock
        self.config = config or B1ControllerConfig()
        self.faults = B1Faults()
        self.mode = b1c.B1Mode.IDLE
        self.commands_received = 0
        self.commands_rejected = 0
        self.last_command: b1c.HighCmd | None = None
        self._last_command_time: float | None = None
        self._velocity = (0.0, 0.0, 0.0)  # plain floats: numpy's per-call cost dominates 3-vectors
        self._body_height = 0.0
        self._last_time: float | None = None
        self._frozen_frame: bytes | None = None
        self._bms = b1c.BmsState(soc=self.config.soc, cell_vol=(3300,) * 30)
        self._foot_force = (self.config.foot_force_standing,) * 4
        self._frame_counter = 0
        # A held command arrives as the same bytes every cycle: decode it once.
        self._decode = last_frame_memo(b1c.decode_high_cmd)
        self._finite_command: b1c.HighCmd | None = None  # the last command found all finite

    @classmethod
    def over_udp(cls, listen: Address, plant: BasePlant | None = None, clock: Clock | None = None,
                 config: B1ControllerConfig | None = None) -> "B1HighLevelController":  # fmt: skip
        """A stand-in listening on `listen` that replies to whoever commands it."""
        transport = UdpTransport(listen, reply_to_sender=True, frame_sizes=(b1c.HIGH_CMD_SIZE,))
        return cls(transport, plant or KinematicBasePlant(), clock or WallClock(), config)

    @property
    def velocity(self) -> tuple[float, float, float]:
        """The lagged body-frame velocity currently commanded to the plant."""
        return self._velocity

    def _receive(self, now: float) -> None:
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                cmd = self._decode(frame)
            except CodecError:
                self.commands_rejected += 1
                continue
            if self.faults.ignore_commands:
                continue
            # A held command is the same frozen object every cycle (the decode is remembered):
            # it was found finite when it first came.
            if cmd is not self._finite_command and not _b1_command_finite(cmd):
                self.commands_rejected += 1
                continue
            self._finite_command = cmd
            self.commands_received += 1
            self.last_command = cmd
            self._last_command_time = now
            if cmd.mode != self.mode and cmd.mode in b1c.B1Mode._value2member_map_:
                self.mode = b1c.B1Mode(cmd.mode)

    def _target_velocity(self, now: float) -> tuple[float, float, float]:
        cmd, lim = self.last_command, self.config.limits
        fresh = self._last_command_time is not None and now - self._last_command_time <= self.config.command_timeout_s
        if cmd is None or not fresh or self.mode != b1c.B1Mode.WALK:
            return (0.0, 0.0, 0.0)
        return (
            min(max(cmd.velocity[0], lim.vx[0]), lim.vx[1]),
            min(max(cmd.velocity[1], lim.vy[0]), lim.vy[1]),
            min(max(cmd.yaw_speed, lim.wz[0]), lim.wz[1]),
        )  # fmt: skip

    def step(self) -> None:
        now = self.clock.now()
        dt = 0.0 if self._last_time is None else max(now - self._last_time, 0.0)
        self._last_time = now
        self._receive(now)
        tx, ty, tz = self._target_velocity(now)
        alpha = 1.0 - math.exp(-dt / self.config.lag_s) if self.config.lag_s > 0 else 1.0
        vx, vy, wz = self._velocity
        self._velocity = (vx + (tx - vx) * alpha, vy + (ty - vy) * alpha, wz + (tz - wz) * alpha)
        self._track_body_height(dt)
        self.plant.command_velocity(*self._velocity)
        self._send_state()

    def _track_body_height(self, dt: float) -> None:
        """Force-stand holds the commanded body height; the other standing modes (walking too)
        the nominal one; lying keeps what it had. The body moves there at `BODY_HEIGHT_RATE`."""
        target = self._body_height
        if self.mode == b1c.B1Mode.FORCE_STAND and self.last_command is not None:
            lo, hi = self.config.limits.body_height
            target = min(max(self.last_command.body_height, lo), hi)
        elif self.mode in (b1c.B1Mode.IDLE, b1c.B1Mode.WALK, b1c.B1Mode.STAND_UP, b1c.B1Mode.RECOVERY):
            target = 0.0
        if target != self._body_height:
            step = b1_model.BODY_HEIGHT_RATE * dt
            self._body_height += min(max(target - self._body_height, -step), step)
            self.plant.command_body_height(self._body_height)

    def state_message(self) -> b1c.HighState:
        """The HighState this controller would report now."""
        x, y, yaw = self.plant.pose()
        vx, vy, wz = self.plant.velocity()
        lying = self.mode in (b1c.B1Mode.STAND_DOWN, b1c.B1Mode.DAMPING)
        height = 0.2 if lying else NOMINAL_BODY_HEIGHT_M + self.plant.body_height()
        force = self._foot_force
        half = yaw / 2.0
        cmd = self.last_command
        # Built every 2 ms cycle: the positional builders skip the frozen dataclasses' __init__
        # (every field given, in declaration order; the defaults where the stand-in has nothing).
        imu = _build_imu(
            (math.cos(half), 0.0, 0.0, math.sin(half)), (0.0, 0.0, wz), (0.0, 0.0, 9.81), (0.0, 0.0, yaw), 30
        )
        gait = cmd.gait_type if cmd is not None and self.mode == b1c.B1Mode.WALK else 0
        return _build_high_state(
            imu, _LEG_MOTORS, self._bms, force, force, int(self.mode), 0.0, gait, 0.0, (x, y, 0.0), height,
            (vx, vy, 0.0), wz, _ZERO4, _ZERO12, _ZERO12, _NO_REMOTE, self._frame_counter, 0, (0, 0), (0, 0), 0, self.config.encrypted_crc,
        )  # fmt: skip

    def _state_frame(self) -> bytes:
        """`encode_high_state(self.state_message())`, packed straight from the values (every
        cycle): the same fields in the wire's order (`b1c.pack_high_state`)."""
        x, y, yaw = self.plant.pose()
        vx, vy, wz = self.plant.velocity()
        mode = self.mode
        height = (
            0.2
            if mode in (b1c.B1Mode.STAND_DOWN, b1c.B1Mode.DAMPING)
            else NOMINAL_BODY_HEIGHT_M + self.plant.body_height()
        )
        half = yaw / 2.0
        cmd = self.last_command
        gait = cmd.gait_type if cmd is not None and mode == b1c.B1Mode.WALK else 0
        f = self._foot_force
        head = [b1c.HEAD, b1c.LEVEL_HIGH, 0, 0, 0, 0, 0, 0, math.cos(half), 0.0, 0.0, math.sin(half), 0.0, 0.0, wz,
                0.0, 0.0, 9.81, 0.0, 0.0, yaw, 30]  # fmt: skip
        tail = [*f, *f, int(mode), 0.0, gait, 0.0, x, y, 0.0, height, vx, vy, 0.0, wz, *_ZERO4, *_ZERO12, *_ZERO12,
                _NO_REMOTE, self._frame_counter, 0]  # fmt: skip
        return b1c.pack_high_state(head, _LEG_MOTORS, self._bms, tail, self.config.encrypted_crc)

    def _send_state(self) -> None:
        if self.faults.silent:
            return
        if self.faults.frozen:
            if self._frozen_frame is None:
                self._frozen_frame = b1c.encode_high_state(self.state_message())
            frame = self._frozen_frame
        else:
            self._frozen_frame = None
            self._frame_counter = (self._frame_counter + 1) & 0xFFFFFFFF
            frame = self._state_frame()
        self.transport.send(frame)


# ============================================================================== Z1

PostureToQ = Callable[[tuple[float, ...], NDArray[np.float64]], "NDArray[np.float64] | None"]
QToPosture = Callable[[NDArray[np.float64]], tuple[float, ...]]


@dataclass(frozen=True)
class Z1ControllerConfig:
    """Limits (rad, rad/s) default to `drivers.z1_model`. hold_after_s: with no command for
    this long the controller holds position. A MoveJ/MoveL ends (state back to JOINTCTRL) when
    the arm is within move_tolerance_rad of the goal, or move_settle_s after the command got
    there (MoveL is approximated by the same joint-space move to the IK solution; the drivers
    only see the FSM sequence and the end state). posture_to_q(posture, q_now) -> q (6,) or None
    enables MoveJ/MoveL (an IK); q_to_posture(q) fills the reported cartesian state (an FK)."""

    lower: tuple[float, ...] = tuple(ARM_LOWER)
    upper: tuple[float, ...] = tuple(ARM_UPPER)
    max_velocity: tuple[float, ...] = tuple(ARM_MAX_VELOCITY)
    gripper_range: tuple[float, float] = (GRIPPER_LOWER, GRIPPER_UPPER)
    gripper_max_velocity: float = math.pi
    hold_after_s: float = 0.1
    move_tolerance_rad: float = 1e-3
    move_settle_s: float = 0.5
    temperature_c: int = 31
    posture_to_q: PostureToQ | None = None
    q_to_posture: QToPosture | None = None


@dataclass
class Z1Faults:
    """Injectable Z1 faults. motor_error / connection / temperature: {joint index 0..6: value}
    for the first motor of that joint (connection: Connection value, put in bits 6-7).
    silent: no state frames; frozen: state content frozen; ignore_commands: commands dropped."""

    silent: bool = False
    frozen: bool = False
    ignore_commands: bool = False
    motor_error: dict[int, int] = field(default_factory=dict)
    connection: dict[int, int] = field(default_factory=dict)
    temperature: dict[int, int] = field(default_factory=dict)

    def clear(self) -> None:
        self.silent = self.frozen = self.ignore_commands = False
        self.motor_error.clear()
        self.connection.clear()
        self.temperature.clear()


_MOVES = (z1c.ArmFSM.MOVEJ, z1c.ArmFSM.MOVEL)


# Built every 2 ms cycle: positional builders skip the frozen dataclasses' __init__.
_build_joint_state = message_builder(z1c.JointState)
_build_recv_state = message_builder(z1c.RecvState)


class Z1Controller(_Threaded):
    """Answers SendCmd frames with RecvState frames, one per `step()`. Starts in PASSIVE.
    A command with a non-finite value is refused (counted in `commands_rejected`)."""

    def __init__(
        self, transport: Transport, plant: ArmPlant, clock: Clock, config: Z1ControllerConfig | None = None
    ) -> None:
        self.transport = transport
        self.plant = plant
        self.clock = clock
        self.config = config or Z1ControllerConfig()
        self.faults = Z1Faults()
        self.fsm = z1c.ArmFSM.PASSIVE
        self.commands_received = 0
        self.last_command: z1c.SendCmd | None = None
        self.refused_transitions = 0
        self.commands_rejected = 0
        self._last_command_time: float | None = None
        self._last_time: float | None = None
        self._lower = np.array(self.config.lower)
        self._upper = np.array(self.config.upper)
        self._vmax = np.array(self.config.max_velocity)
        # The per-cycle tracking runs on plain floats: numpy's per-call cost dominates 7-vectors.
        self._lower6, self._upper6, self._vmax6 = self._lower.tolist(), self._upper.tolist(), self._vmax.tolist()
        q = plant.joint_positions()
        self._q_cmd: list[float] = q.tolist()  # 7: what the plant is told
        self._target: list[float] = q.tolist()
        self._target_dq: list[float] = [0.0] * 7
        self._decode = last_frame_memo(z1c.decode_send_cmd)  # a held command repeats its bytes
        self._finite_command: z1c.SendCmd | None = None  # the last command found all finite
        self._nominal_pair = (z1c.motor_status(self.config.temperature_c, 0, 0),) * 2
        self._move_goal: NDArray[np.float64] | None = None
        self._move_speed = 0.0
        self._move_reached_at: float | None = None
        self._frozen_frame: bytes | None = None

    @classmethod
    def over_udp(cls, listen: Address, plant: ArmPlant | None = None, clock: Clock | None = None,
                 config: Z1ControllerConfig | None = None) -> "Z1Controller":  # fmt: skip
        transport = UdpTransport(listen, reply_to_sender=True, frame_sizes=(z1c.SEND_CMD_SIZE,))
        return cls(transport, plant or KinematicArmPlant(), clock or WallClock(), config)

    # ------------------------------------------------------------------ FSM
    def _allowed(self, new: int) -> bool:
        cur = self.fsm
        if new == cur:
            return True
        if cur in _MOVES:
            return new == z1c.ArmFSM.PASSIVE  # a move runs to its end unless the arm goes passive
        if new == z1c.ArmFSM.LOWCMD:
            return cur == z1c.ArmFSM.PASSIVE
        if new == z1c.ArmFSM.PASSIVE:
            return True
        if new == z1c.ArmFSM.JOINTCTRL:
            return cur in (z1c.ArmFSM.PASSIVE, z1c.ArmFSM.LOWCMD, z1c.ArmFSM.CARTESIAN)
        if new in _MOVES:
            return cur == z1c.ArmFSM.JOINTCTRL and self.config.posture_to_q is not None
        return False

    def _enter(self, new: int, cmd: z1c.SendCmd) -> None:
        q = self.plant.joint_positions()
        if new in _MOVES:
            payload = cmd.payload
            goal = None
            if isinstance(payload, z1c.TrajCmd) and self.config.posture_to_q is not None:
                goal = self.config.posture_to_q(tuple(payload.posture0), q[:6])
            if goal is None or not np.all(np.isfinite(goal)):
                self.refused_transitions += 1
                return
            grip = min(max(payload.gripper_pos, self.config.gripper_range[0]), self.config.gripper_range[1])  # type: ignore[union-attr]
            self._move_goal = np.append(np.clip(np.asarray(goal, dtype=np.float64), self._lower, self._upper), grip)
            self._move_speed = float(min(max(payload.max_speed, 0.05), np.min(self._vmax)))  # type: ignore[union-attr]
        self._q_cmd = q.tolist()
        self._target = q.tolist()
        self._target_dq = [0.0] * 7
        self.fsm = z1c.ArmFSM(new)

    def _receive(self, now: float) -> None:
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                cmd = self._decode(frame)
            except CodecError:
                self.commands_rejected += 1
                continue
            if self.faults.ignore_commands:
                continue
            if cmd is not self._finite_command and not _z1_command_finite(cmd):  # see the B1's
                self.commands_rejected += 1
                continue
            self._finite_command = cmd
            self.commands_received += 1
            self.last_command = cmd
            self._last_command_time = now
            if cmd.state == z1c.ArmFSM.INVALID:
                continue  # "no change": what a client sends before it knows the arm's state
            if cmd.state != self.fsm:
                if cmd.state in z1c.ArmFSM._value2member_map_ and self._allowed(cmd.state):
                    self._enter(cmd.state, cmd)
                else:
                    self.refused_transitions += 1
                    continue
            self._apply(cmd)

    def _apply(self, cmd: z1c.SendCmd) -> None:
        if self.fsm in (z1c.ArmFSM.JOINTCTRL, z1c.ArmFSM.LOWCMD) and isinstance(cmd.payload, z1c.JointCmds):
            if cmd.track or self.fsm == z1c.ArmFSM.LOWCMD:
                pos = [j.pos for j in cmd.payload.joints]
                w = [j.w for j in cmd.payload.joints]
                if all_finite(pos) and all_finite(w):
                    if self.fsm == z1c.ArmFSM.LOWCMD:
                        pos[6] = -abs(pos[6])
                    self._target, self._target_dq = pos, w

    # ------------------------------------------------------------------ cycle
    def step(self) -> None:
        now = self.clock.now()
        dt = 0.0 if self._last_time is None else max(now - self._last_time, 0.0)
        self._last_time = now
        self._receive(now)
        stale = self._last_command_time is None or now - self._last_command_time > self.config.hold_after_s
        if self.fsm in (z1c.ArmFSM.JOINTCTRL, z1c.ArmFSM.LOWCMD):
            if stale:
                self._target, self._target_dq = self._q_cmd.copy(), [0.0] * 7
            self._track(self._target, dt, self._vmax6)
        elif self.fsm in _MOVES and self._move_goal is not None:
            self._track(self._move_goal.tolist(), dt, [self._move_speed] * 6)
            # Done once the arm (not just the command) is there, so the state that says JOINTCTRL
            # also shows the final position; a physical plant gets `move_settle_s` to settle.
            if np.allclose(self._q_cmd, self._move_goal, atol=1e-9):
                if self._move_reached_at is None:
                    self._move_reached_at = now
                settled = np.allclose(
                    self.plant.joint_positions(), self._move_goal, atol=self.config.move_tolerance_rad
                )
                if settled or now - self._move_reached_at >= self.config.move_settle_s:
                    self.fsm = z1c.ArmFSM.JOINTCTRL
                    self._target, self._move_goal, self._move_reached_at = self._q_cmd.copy(), None, None
        self._send_state()

    def _track(self, target: list[float], dt: float, vmax: list[float]) -> None:
        """Move the commanded position toward `target` (7) at no more than `vmax` (6, rad/s)
        and the gripper's limit. Plain floats, clipped as `np.clip` clips (`clip_float`)."""
        lo, hi = self.config.gripper_range
        goal = [clip_float(t, a, b) for t, a, b in zip(target, self._lower6, self._upper6)]
        goal.append(min(max(target[6], lo), hi))
        limits = [v * dt for v in vmax]
        limits.append(self.config.gripper_max_velocity * dt)
        step = [clip_float(g - q, -lim, lim) for g, q, lim in zip(goal, self._q_cmd, limits)]
        self._q_cmd = q_cmd = [q + d for q, d in zip(self._q_cmd, step)]
        dq = [d / dt for d in step[:6]] if dt > 0 else [0.0] * 6
        self.plant.command_joints(np.array(q_cmd[:6]), np.array(dq), q_cmd[6])

    def _state_fields(self) -> tuple[int, list[float], list[float], list[float], list[tuple[z1c.MotorStatus, ...]],
                                     tuple[float, ...]]:  # fmt: skip
        """(FSM state, torques, velocities, positions, motor-state pairs, cartesian) reported now."""
        q_arr = self.plant.joint_positions()
        q, dq, tau = q_arr.tolist(), self.plant.joint_velocities().tolist(), self.plant.joint_torques().tolist()
        f = self.faults
        healthy = self._nominal_pair
        if f.temperature or f.motor_error or f.connection:
            nominal = healthy[1]
            pairs = [(z1c.motor_status(f.temperature.get(i, self.config.temperature_c), f.motor_error.get(i, 0),
                                       (f.connection.get(i, 0) & 0x3) << 6), nominal) for i in range(7)]  # fmt: skip
        else:
            pairs = [healthy] * 7
        cart = tuple(self.config.q_to_posture(q_arr[:6])) if self.config.q_to_posture else (0.0,) * 6
        return int(self.fsm), tau, dq, q, pairs, cart

    def state_message(self) -> z1c.RecvState:
        """The RecvState this controller would report now."""
        fsm, tau, dq, q, pairs, cart = self._state_fields()
        build = _build_joint_state
        joints = [build(tau[i], dq[i], 0.0, q[i], pairs[i]) for i in range(7)]
        return _build_recv_state(fsm, tuple(joints), cart)

    def _state_frame(self) -> bytes:
        """`encode_recv_state(self.state_message())`, packed straight from the values (every cycle)."""
        fsm, tau, dq, q, pairs, cart = self._state_fields()
        return z1c.encode_recv_fields(fsm, tau, dq, _ZERO7, q, pairs, cart)

    def _send_state(self) -> None:
        if self.faults.silent:
            return
        if self.faults.frozen:
            if self._frozen_frame is None:
                self._frozen_frame = z1c.encode_recv_state(self.state_message())
            frame = self._frozen_frame
        else:
            self._frozen_frame = None
            frame = self._state_frame()
        self.transport.send(frame)
