"""`Z1Arm`: the Unitree Z1 arm through the V2 SDK's UDP protocol to `z1_controller`.

One `step()` = one 2 ms cycle: decode every waiting RecvState, run the watchdogs and fault
checks, send one SendCmd. FSM changes are sent and then confirmed from the reported state.
In JOINTCTRL the driver streams (q, qd) targets with track=1, from a `JointTrajectory`
(`follow`), from a caller's stream (`set_joint_target`), or a hold. Joint position, velocity
and gripper limits are enforced here, on every frame, whatever the source.
"""

from __future__ import annotations

import functools
import math
import operator
import struct
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from drivers.clock import Clock
from drivers.codecs import CodecError, last_frame_memo, message_builder
from drivers.codecs.z1 import (
    RECV_ACC,
    RECV_CARTESIAN,
    RECV_MOTORS,
    RECV_POS,
    RECV_STATE,
    RECV_T,
    RECV_W,
    ArmFSM,
    Connection,
    JointCmd,
    JointCmds,
    MotorError,
    MotorStatus,
    RecvState,
    SendCmd,
    TrajCmd,
    TrajType,
    decode_recv_state,
    encode_send_cmd,
    motor_pair,
    unpack_recv_state,
)
from drivers.control_loop import DriverCore
from drivers.messages import FaultKind, JointTrajectory, LimitError, ModeError, Z1State
from drivers.transport import Transport
from drivers.z1_model import ARM_LOWER, ARM_MAX_VELOCITY, ARM_UPPER, GRIPPER_LOWER, GRIPPER_UPPER

CONTROLLER_ADDRESS = ("127.0.0.1", 8071)
"""Where `z1_controller` listens for the user program (UDP)."""
LOCAL_PORT = 8072
"""The port the user program binds."""
LOWCMD_KP = (20.0, 30.0, 30.0, 20.0, 15.0, 10.0, 20.0)
LOWCMD_KD = (2000.0,) * 7


def _q7(q: NDArray[np.floating], gripper: float) -> NDArray[np.float64]:
    """Six joints plus the gripper as one (7,) array."""
    out = np.empty(7)
    out[:6] = q
    out[6] = gripper
    return out


def _tuple(a: NDArray[np.floating]) -> tuple[float, ...]:
    return tuple(float(x) for x in a)


def _floats(a: "NDArray[np.floating] | list[float]") -> list[float]:
    """A fresh list of plain floats from an array or a list (the per-cycle maths runs on these:
    numpy's per-call cost dominates 7-vectors)."""
    return a.tolist() if isinstance(a, np.ndarray) else [float(x) for x in a]


def clip_float(x: float, lo: float, hi: float) -> float:
    """`np.clip` of float arrays, one element, to the bit: a tie goes to the bound (so 0.0
    against -0.0 comes out as numpy's array clip gives it), a NaN value or bound gives NaN.
    For the per-cycle maths on 7-vectors, where numpy's per-call cost is most of the work."""
    if x != x:
        return x
    x = x if x > lo else lo
    if x != x:  # a NaN bound
        return x
    return x if x < hi else hi


_ZEROS7 = (0.0,) * 7
_FSM_BY_VALUE: dict[int, ArmFSM] = dict(ArmFSM._value2member_map_)  # type: ignore[arg-type]
_SENT_Q = struct.Struct("<14d")  # a streamed frame's positions and velocities, compared bit for bit
_build_joint_cmd = message_builder(JointCmd)
_build_z1_state = message_builder(Z1State)


@functools.lru_cache(maxsize=64)
def _plain_command(state: ArmFSM, track: int) -> SendCmd:
    """`SendCmd(state, track, JointCmds())`, shared: frozen, and sent every cycle outside JOINTCTRL."""
    return SendCmd(state=state, track=track, payload=JointCmds())


@dataclass(frozen=True)
class Z1Config:
    """Driver settings: rad, rad/s, s, degC. Limits default to the URDF (`drivers.z1_model`).

    max_temperature_c is not published by Unitree (an assumption; change it per arm).
    start_tolerance_rad: how far a trajectory's first sample may be from the measured q.
    fault_debounce_frames: consecutive state frames a motor fault must show before it latches.
    """

    rate_hz: float = 500.0
    state_timeout_s: float = 0.1
    command_timeout_s: float = 0.2
    fsm_timeout_s: float = 1.0
    lower: tuple[float, ...] = field(default_factory=lambda: _tuple(ARM_LOWER))
    upper: tuple[float, ...] = field(default_factory=lambda: _tuple(ARM_UPPER))
    max_velocity: tuple[float, ...] = field(default_factory=lambda: _tuple(ARM_MAX_VELOCITY))
    gripper_range: tuple[float, float] = (GRIPPER_LOWER, GRIPPER_UPPER)
    gripper_max_velocity: float = math.pi
    max_temperature_c: int = 80
    start_tolerance_rad: float = 0.05
    limit_tolerance_rad: float = 1e-6
    fault_debounce_frames: int = 3
    stop_frames_on_close: int = 3
    name: str = "z1"

    def __post_init__(self) -> None:
        if not (len(self.lower) == len(self.upper) == len(self.max_velocity) == 6):
            raise ValueError("Z1Config: lower, upper and max_velocity need 6 values each")
        if any(lo > hi for lo, hi in zip(self.lower, self.upper)) or min(self.max_velocity) <= 0:
            raise ValueError("Z1Config: need lower <= upper and positive max_velocity")


def _motor_arrays(motors: tuple[MotorStatus, ...]) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """(temperatures, errors, connection) as read-only (7, 2) arrays for 14 motor statuses."""
    table = np.array([(m.temperature, m.error, m.connection) for m in motors], dtype=np.int64).reshape(7, 2, 3)
    table.setflags(write=False)
    return table[:, :, 0], table[:, :, 1], table[:, :, 2]


_MOTOR_ARRAYS: dict[tuple[int, ...], tuple[tuple[MotorStatus, ...], tuple[NDArray[np.int64], ...]]] = {}


def _motor_arrays_cached(motors: tuple[MotorStatus, ...]) -> tuple[NDArray[np.int64], ...]:
    # Keyed by identity: the codec memoises statuses, so a healthy arm repeats the same 14
    # objects every frame; the entry keeps them alive, so their ids cannot be reused.
    key = tuple(map(id, motors))
    hit = _MOTOR_ARRAYS.get(key)
    if hit is None:
        if len(_MOTOR_ARRAYS) > 64:
            _MOTOR_ARRAYS.clear()
        hit = _MOTOR_ARRAYS[key] = (motors, _motor_arrays(motors))
    return hit[1]


def state_from_recv(msg: RecvState, stamp: float) -> Z1State:
    """The driver-level view of a RecvState frame."""
    joints = msg.joints
    arrays = _motor_arrays_cached(tuple(m for j in joints for m in j.motors))
    return _z1_state(msg.state, [j.pos for j in joints], [j.w for j in joints], [j.t for j in joints],
                     msg.cartesian, arrays, stamp)  # fmt: skip


def _z1_state(state: int, pos: "Sequence[float]", w: "Sequence[float]", t: "Sequence[float]",
              cartesian: "Sequence[float]", motor_arrays: tuple[NDArray[np.int64], ...], stamp: float) -> Z1State:  # fmt: skip
    """`Z1State` from a frame's values: FSM state, the joints' position, velocity and torque
    (7 each, gripper last), the cartesian state and the motor arrays."""
    values = np.array([*pos, *w, *t])  # one array, three views: q, dq, tau of the six joints
    temperatures, errors, connection = motor_arrays
    return _build_z1_state(stamp, int(state), values[0:6], values[7:13], values[14:20], float(pos[6]), float(w[6]),
                           float(t[6]), temperatures, errors, connection, tuple(cartesian))  # fmt: skip


class Z1Arm(DriverCore):
    """The Z1 arm. Construct with a transport (UDP bound to 8072, sending to 127.0.0.1:8071 where
    `z1_controller` runs), a clock and a `Z1Config`; `step()` in lock-step or `start()`.

    Faults (motor error bits, disconnection / CRC-error bits, over-temperature, stale state, an
    FSM change that is never confirmed) latch `fault`; the arm then holds its last measured
    position and commands raise `DriverFaultError`. `stop()` holds the current position.
    """

    def __init__(self, transport: Transport, clock: Clock, config: Z1Config | None = None) -> None:
        self.config = config or Z1Config()
        super().__init__(transport, clock, self.config.rate_hz, self.config.name)
        cfg = self.config
        self._lower = np.array(cfg.lower)
        self._upper = np.array(cfg.upper)
        self._vmax = np.array(cfg.max_velocity)
        self._vmax7 = _q7(self._vmax, cfg.gripper_max_velocity)
        # Plain-float copies for the per-cycle maths (see `_floats`).
        self._lower6, self._upper6, self._vmax7_list = self._lower.tolist(), self._upper.tolist(), self._vmax7.tolist()
        margin = 0.5  # how far outside its range a reported position may be before the frame is corrupt
        ranges = [*zip(cfg.lower, cfg.upper), cfg.gripper_range]
        self._plausible_lo = [lo - margin for lo, _ in ranges]
        self._plausible_hi = [hi + margin for _, hi in ranges]
        self._decode = last_frame_memo(decode_recv_state)  # for `raw_state`, on demand
        self._state: Z1State | None = None
        self._fsm: ArmFSM | None = None  # the reported FSM state, as ArmFSM (INVALID if unknown)
        self._measured7: list[float] | None = None  # the reported q, joints then gripper
        self._motor_pairs: tuple[object, ...] | None = None  # the last frame's motor statuses ...
        self._motor_info: tuple[tuple[NDArray[np.int64], ...], bool] | None = None  # ... as arrays, and suspect?
        self._stream_cmd: tuple[bytes, SendCmd] | None = None  # the last streamed frame, by its values
        self._encoded: tuple[SendCmd | None, bytes] = (None, b"")  # the last frame sent, encoded
        self._raw_frame: bytes | None = None  # the latest accepted state frame (`raw_state` decodes it)
        self._state_time: float | None = None
        self._watch_from: float | None = None
        self._requested_fsm: ArmFSM | None = None
        self._fsm_request_time: float | None = None
        self._fsm_payload: TrajCmd | None = None
        self._move_seen = False
        # Streaming: the position last sent (7: joints + gripper) and the source of new targets.
        self._sent_q: NDArray[np.float64] | None = None
        self._hold_q: NDArray[np.float64] | None = None
        self._gripper_target: float | None = None
        self._trajectory: JointTrajectory | None = None
        self._traj_t0: float | None = None
        self._traj_done = False
        self._stream_q: NDArray[np.float64] | None = None
        self._stream_qd: NDArray[np.float64] | None = None
        self._stream_time: float | None = None
        self._low: tuple[NDArray[np.float64], ...] | None = None
        self._holding_for_fault = False
        self._suspect: dict[FaultKind, int] = {}
        self._suspect_any = False
        self.last_command: SendCmd | None = None

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> Z1State | None:
        return self._state

    @property
    def raw_state(self) -> RecvState | None:
        """The latest accepted RecvState exactly as decoded (every wire field). Decoded when
        asked: the cycle reads the frame's values without building the message."""
        frame = self._raw_frame
        return None if frame is None else self._decode(frame)

    def state_age(self) -> float:
        return math.inf if self._state_time is None else self.clock.now() - self._state_time

    @property
    def frames_rejected(self) -> int:
        """Every state frame refused: by the transport (wrong size, wrong sender) and here
        (undecodable, implausible)."""
        return self.stats.frames_rejected + self.transport.counters.rejected

    @property
    def fsm(self) -> ArmFSM | None:
        """The FSM state the controller reports (None before the first frame)."""
        return self._fsm

    @property
    def requested_fsm(self) -> ArmFSM | None:
        return self._requested_fsm

    @property
    def fsm_confirmed(self) -> bool:
        """True when the reported FSM state equals the requested one."""
        return self._requested_fsm is not None and self.fsm == self._requested_fsm

    @property
    def following(self) -> bool:
        """True while a trajectory is being streamed (or waits for JOINTCTRL to start)."""
        return self._trajectory is not None and not self._traj_done

    @property
    def trajectory_done(self) -> bool:
        return self._traj_done

    @property
    def trajectory_progress(self) -> float:
        """Seconds into the current trajectory (0 before it starts)."""
        if self._traj_t0 is None:
            return 0.0
        return max(self.clock.now() - self._traj_t0, 0.0)

    @property
    def move_done(self) -> bool:
        """After `move_j`/`move_l`: the controller reported the move and returned to JOINTCTRL."""
        return self._move_seen and self.fsm == ArmFSM.JOINTCTRL

    # ------------------------------------------------------------------ FSM requests
    def request_fsm(self, state: ArmFSM) -> None:
        """Ask the controller for FSM `state`; confirmed later from the reported state."""
        state = ArmFSM(state)
        with self._lock:
            self._check_fault()
            if state == ArmFSM.LOWCMD and self.fsm not in (ArmFSM.PASSIVE, ArmFSM.LOWCMD):
                raise ModeError(f"{self.name}: LOWCMD can only be entered from PASSIVE (now {self.fsm!r})")
            if state in (ArmFSM.MOVEJ, ArmFSM.MOVEL, ArmFSM.MOVEC) and self._fsm_payload is None:
                raise ModeError(f"{self.name}: use move_j/move_l for {state.name}")
            if state != self._requested_fsm:
                self._requested_fsm = state
                self._fsm_request_time = self.clock.now()
            if state != ArmFSM.JOINTCTRL:
                self._cancel_streams()

    def passive(self) -> None:
        """Motors unpowered: the arm falls under gravity unless supported."""
        self.request_fsm(ArmFSM.PASSIVE)

    def joint_ctrl(self) -> None:
        """Joint position control, holding the current position until given targets."""
        self.request_fsm(ArmFSM.JOINTCTRL)

    def low_cmd(
        self,
        q: NDArray[np.floating] | None = None,
        kp: tuple[float, ...] = LOWCMD_KP,
        kd: tuple[float, ...] = LOWCMD_KD,
    ) -> None:
        """LOWCMD (only from PASSIVE): per-joint PD on q (7 incl. gripper; default: hold current)."""
        with self._lock:
            self.request_fsm(ArmFSM.LOWCMD)
            cur = self._measured_q7()
            target = cur if q is None else np.asarray(q, dtype=np.float64).reshape(7)
            if target is None:
                raise ModeError(f"{self.name}: no state yet; cannot hold in LOWCMD")
            self._check_limits(target[:6], "low_cmd q")
            self._low = (target.copy(), np.asarray(kp, float), np.asarray(kd, float))

    def move_j(self, posture: tuple[float, ...], gripper: float = 0.0, max_speed: float = 1.0) -> None:
        """Controller-side joint move to a flange posture (roll, pitch, yaw, x, y, z); `move_done`
        tells when it finished. max_speed rad/s in (0, pi]."""
        self._move(ArmFSM.MOVEJ, TrajType.MOVEJ, posture, gripper, max_speed, math.pi)

    def move_l(self, posture: tuple[float, ...], gripper: float = 0.0, max_speed: float = 0.3) -> None:
        """Controller-side straight-line move; max_speed m/s in (0, 0.3]."""
        self._move(ArmFSM.MOVEL, TrajType.MOVEL, posture, gripper, max_speed, 0.3)

    def _move(
        self, fsm: ArmFSM, traj: TrajType, posture: tuple[float, ...], gripper: float, speed: float, top: float
    ) -> None:
        p = tuple(float(x) for x in posture)
        if len(p) != 6 or not all(math.isfinite(x) for x in p):
            raise LimitError(f"{self.name}.{fsm.name.lower()}: posture needs 6 finite values, got {posture!r}")
        if not 0.0 < speed <= top:
            raise LimitError(f"{self.name}.{fsm.name.lower()}: max_speed {speed} outside (0, {top}]")
        self._check_gripper(gripper)
        with self._lock:
            self._check_fault()
            if self.fsm != ArmFSM.JOINTCTRL:
                raise ModeError(f"{self.name}: {fsm.name} needs JOINTCTRL first (now {self.fsm!r})")
            self._fsm_payload = TrajCmd(traj_type=traj, posture0=p, gripper_pos=-abs(gripper), max_speed=speed)
            self._move_seen = False
            self.request_fsm(fsm)

    # ------------------------------------------------------------------ streaming
    def follow(self, trajectory: JointTrajectory) -> None:
        """Stream `trajectory` at the control rate from the next cycle in JOINTCTRL.

        Refused with LimitError (nothing moves) if any sample leaves the joint, velocity or
        gripper limits, or the first sample is more than `start_tolerance_rad` from the measured
        position. Enters JOINTCTRL first if needed.
        """
        if not isinstance(trajectory, JointTrajectory):
            raise LimitError(f"{self.name}.follow: expected a JointTrajectory, got {type(trajectory).__name__}")
        self._check_limits(trajectory.q, "follow: trajectory q")
        over = np.abs(trajectory.qd) > self._vmax * (1 + 1e-6)
        if np.any(over):
            i, j = np.argwhere(over)[0]
            raise LimitError(f"{self.name}.follow: sample {i} joint{j + 1} qd={trajectory.qd[i, j]:.4f} rad/s "
                             f"exceeds {self._vmax[j]:.4f}")  # fmt: skip
        if trajectory.gripper is not None:
            for i, g in enumerate(trajectory.gripper):
                self._check_gripper(float(g), f"follow: sample {i} gripper")
        with self._lock:
            self._check_fault()
            current = self._measured_q7()
            if current is None:
                raise ModeError(f"{self.name}.follow: no arm state yet")
            gap = np.abs(trajectory.q[0] - current[:6])
            if np.max(gap) > self.config.start_tolerance_rad:
                j = int(np.argmax(gap))
                raise LimitError(f"{self.name}.follow: trajectory starts {gap[j]:.3f} rad from the measured joint{j + 1} "
                                 f"(tolerance {self.config.start_tolerance_rad} rad)")  # fmt: skip
            self.request_fsm(ArmFSM.JOINTCTRL)
            self._cancel_streams()
            self._trajectory = trajectory
            self._traj_t0 = None
            self._traj_done = False

    def set_joint_target(self, q: NDArray[np.floating], qd: NDArray[np.floating] | None = None) -> None:
        """Stream one target (6 joints, rad; rad/s). Refresh it faster than `command_timeout_s`,
        or the arm holds where it is. Targets outside the limits raise LimitError."""
        q = np.asarray(q, dtype=np.float64).reshape(6)
        qd = np.zeros(6) if qd is None else np.asarray(qd, dtype=np.float64).reshape(6)
        self._check_limits(q, "set_joint_target q")
        if not np.all(np.isfinite(qd)) or np.any(np.abs(qd) > self._vmax * (1 + 1e-6)):
            raise LimitError(f"{self.name}.set_joint_target: qd {qd} must be finite and within {self._vmax}")
        with self._lock:
            self._check_fault()
            self.request_fsm(ArmFSM.JOINTCTRL)
            self._trajectory = None
            self._stream_q, self._stream_qd, self._stream_time = q, qd, self.clock.now()

    def set_gripper(self, q: float) -> None:
        """Gripper target, rad in [-pi/2, 0] (negative = open); moves at the gripper's speed limit."""
        self._check_gripper(q)
        with self._lock:
            self._check_fault()
            self._gripper_target = float(q)

    def stop(self) -> None:
        """Cancel any motion and hold the current measured position (allowed while faulted)."""
        with self._lock:
            self._cancel_streams()
            self._hold_q = self._measured_q7()

    def _cancel_streams(self) -> None:
        if self._trajectory is not None and not self._traj_done:
            self._traj_done = True
        self._trajectory = None
        self._stream_q = self._stream_qd = self._stream_time = None
        self._hold_q = None

    # ------------------------------------------------------------------ checks
    def _check_limits(self, q: NDArray[np.floating], what: str) -> None:
        q = np.asarray(q, dtype=np.float64)
        if not np.all(np.isfinite(q)):
            raise LimitError(f"{self.name}.{what}: values must be finite")
        tol = self.config.limit_tolerance_rad
        bad = (q < self._lower - tol) | (q > self._upper + tol)
        if np.any(bad):
            idx = np.argwhere(bad)[0]
            j = int(idx[-1])
            where = f"sample {int(idx[0])} " if q.ndim == 2 else ""
            value = q[tuple(idx)]
            raise LimitError(f"{self.name}.{what}: {where}joint{j + 1} = {value:.4f} rad outside "
                             f"[{self._lower[j]:.4f}, {self._upper[j]:.4f}]")  # fmt: skip

    def _check_gripper(self, q: float, what: str = "set_gripper") -> None:
        lo, hi = self.config.gripper_range
        if not isinstance(q, (int, float)) or not math.isfinite(q) or not lo - 1e-9 <= q <= hi + 1e-9:
            raise LimitError(f"{self.name}.{what}: {q!r} rad outside [{lo:.4f}, {hi:.4f}] (negative = open)")

    def _measured_q7(self) -> NDArray[np.float64] | None:
        s = self._state
        if s is None:
            return None
        return _q7(s.q, s.gripper_q)

    # ------------------------------------------------------------------ cycle
    def _read_states(self, now: float) -> None:
        while (frame := self.transport.receive(0.0)) is not None:
            try:
                v = unpack_recv_state(frame)
            except CodecError:
                self.stats.frames_rejected += 1
                continue
            state, cartesian = v[RECV_STATE], v[RECV_CARTESIAN]
            pos, w, t = v[RECV_POS], v[RECV_W], v[RECV_T]
            if not self._plausible(state, pos, w, t, v[RECV_ACC], cartesian):
                self.stats.frames_rejected += 1
                continue
            self.stats.states_received += 1
            self._raw_frame = bytes(frame)
            pairs = tuple(map(motor_pair, v[RECV_MOTORS]))
            self._state = _z1_state(state, pos, w, t, cartesian, self._motor_arrays(pairs), now)
            self._fsm = _FSM_BY_VALUE.get(state, ArmFSM.INVALID)
            self._measured7 = list(pos)
            if self._requested_fsm is not None and state == self._requested_fsm:
                self._fsm_request_time = None  # confirmed: the FSM watchdog is done with it
            self._state_time = now
            if state in (ArmFSM.MOVEJ, ArmFSM.MOVEL, ArmFSM.MOVEC):
                self._move_seen = True

    def _plausible(self, state: int, pos: "Sequence[float]", w: "Sequence[float]", t: "Sequence[float]",
                   acc: "Sequence[float]", cartesian: "Sequence[float]") -> bool:  # fmt: skip
        """Sanity filter standing in for the checksum the Z1 protocol lacks: a frame with an unknown
        FSM state, non-finite values or positions far outside the joint ranges is corrupt.
        The frame's values: FSM state, the joints' position, velocity, torque and acceleration
        (7 each) and the cartesian state. Plain Python on purpose: it runs every cycle on 7
        joints, where numpy's overhead dominates."""
        if state not in _FSM_BY_VALUE:
            return False
        # A NaN or inf in any term makes the sum one; float32 wire values cannot overflow it.
        if not math.isfinite(sum(pos) + sum(w) + sum(t) + sum(acc)):
            return False
        if max(map(abs, w)) >= 100.0 or max(map(abs, t)) >= 1000.0:
            return False
        if not all(map(operator.le, self._plausible_lo, pos)) or not all(map(operator.le, pos, self._plausible_hi)):
            return False
        return all(map(math.isfinite, cartesian))

    def _motor_arrays(self, pairs: tuple[tuple[MotorStatus, ...], ...]) -> tuple[NDArray[np.int64], ...]:
        """The motor statuses (7 joints' pairs) as (7, 2) arrays, and whether any needs
        `_check_motors`, reused while a frame repeats the last one's statuses (the codec shares
        equal ones)."""
        if pairs != self._motor_pairs or self._motor_info is None:
            limit = self.config.max_temperature_c
            suspect = any(m.error or m.connection_bits & 0xC0 or m.temperature > limit for pair in pairs for m in pair)
            self._motor_pairs = pairs
            self._motor_info = (_motor_arrays_cached(tuple(m for pair in pairs for m in pair)), suspect)
        return self._motor_info[0]

    def _check_health(self, now: float) -> None:
        cfg = self.config
        candidates = [t for t in (self._state_time, self._watch_from) if t is not None]
        reference = max(candidates) if candidates else None
        if reference is not None and now - reference > cfg.state_timeout_s:
            self.stats.state_timeouts += 1 if self._fault is None else 0
            age = "never received" if self._state_time is None else f"{(now - self._state_time) * 1000:.0f} ms old"
            self._raise_fault(FaultKind.STATE_TIMEOUT, f"Z1 state {age} (limit {cfg.state_timeout_s * 1000:.0f} ms)")
        s = self._state
        if s is not None and self._raw_frame is not None and self._state_time == now:
            if self._suspect_any or (self._motor_info is not None and self._motor_info[1]):
                self._check_motors(s)
        if (
            self._requested_fsm is not None
            and not self.fsm_confirmed
            and self._fsm_request_time is not None
            and now - self._fsm_request_time > cfg.fsm_timeout_s
            and not (self._requested_fsm in (ArmFSM.MOVEJ, ArmFSM.MOVEL, ArmFSM.MOVEC) and self._move_seen)
        ):
            self._raise_fault(FaultKind.CONTROLLER, f"FSM change to {self._requested_fsm.name} not confirmed within "
                                                    f"{cfg.fsm_timeout_s} s (reported {self.fsm!r})")  # fmt: skip

    def _check_motors(self, s: Z1State) -> None:
        """Motor error, connection and temperature checks. The Z1 protocol has no checksum, so a
        condition must persist for `fault_debounce_frames` consecutive frames before it latches:
        one corrupted frame must not stop the arm, a real fault stops it within a few ms."""
        cfg = self.config
        found: dict[FaultKind, str] = {}
        if np.any(s.motor_errors):
            j, m = (int(x) for x in np.argwhere(s.motor_errors)[0])
            value = int(s.motor_errors[j, m])
            found[FaultKind.MOTOR_ERROR] = f"joint {j + 1} motor {m}: error {value:#04x} ({MotorError(value & 0x27)!r})"
        if np.any(s.connection != Connection.OK):
            j, m = (int(x) for x in np.argwhere(s.connection != Connection.OK)[0])
            value = int(s.connection[j, m])
            found[FaultKind.DISCONNECTED] = (
                f"joint {j + 1} motor {m}: connection {Connection(value) if value in (1, 2) else value!r}"
            )
        if np.any(s.temperatures > cfg.max_temperature_c):
            j, m = (int(x) for x in np.argwhere(s.temperatures > cfg.max_temperature_c)[0])
            found[FaultKind.OVER_TEMPERATURE] = (f"joint {j + 1} motor {m}: {int(s.temperatures[j, m])} degC "
                                                 f"> {cfg.max_temperature_c} degC")  # fmt: skip
        for kind in (FaultKind.MOTOR_ERROR, FaultKind.DISCONNECTED, FaultKind.OVER_TEMPERATURE):
            if kind in found:
                self._suspect[kind] = self._suspect.get(kind, 0) + 1
                if self._suspect[kind] >= cfg.fault_debounce_frames:
                    self._raise_fault(kind, found[kind])
            else:
                self._suspect[kind] = 0
        self._suspect_any = any(self._suspect.values())

    def _stream_target(self, now: float) -> "tuple[NDArray[np.float64], NDArray[np.float64]] | None":
        """(q7, qd7) to aim at this cycle in JOINTCTRL, before rate limiting; None = hold."""
        measured = self._measured7
        grip = self._gripper_target
        if self._trajectory is not None and not self._traj_done:
            if self.fsm != ArmFSM.JOINTCTRL:
                return None  # wait for JOINTCTRL before the clock of the trajectory starts
            if self._traj_t0 is None:
                self._traj_t0 = now
            q, qd, g = self._trajectory.sample(now - self._traj_t0)
            if now - self._traj_t0 >= self._trajectory.duration:
                self._traj_done = True
                self._hold_q = _q7(q, g if g is not None else (grip if grip is not None else measured[6]))  # type: ignore[index]
            if g is not None:
                self._gripper_target = grip = g
            return _q7(q, grip if grip is not None else measured[6]), _q7(qd, 0.0)  # type: ignore[index]
        if self._stream_q is not None and self._stream_time is not None:
            if now - self._stream_time <= self.config.command_timeout_s:
                g = grip if grip is not None else measured[6]  # type: ignore[index]
                return _q7(self._stream_q, g), _q7(self._stream_qd, 0.0)
            # Stale stream: hold where the arm was last sent to, and count it once.
            self.stats.command_timeouts += 1
            self._stream_q = self._stream_qd = self._stream_time = None
            self._hold_q = self._sent_q.copy() if self._sent_q is not None else measured  # type: ignore[assignment]
        return None

    def _joint_frame(self, now: float) -> SendCmd:
        """The streamed JOINTCTRL frame: the target clamped to the limits, rate limited from the
        position last sent. Plain floats (`_floats`, `clip_float`: the same bits as numpy's)."""
        target = None if self._fault is not None else self._stream_target(now)
        if self._sent_q is None or self.fsm != ArmFSM.JOINTCTRL:
            self._sent_q = list(self._measured7)  # type: ignore[arg-type]
        sent = _floats(self._sent_q)
        if target is None:
            q_goal = _floats(self._hold_q if self._hold_q is not None else sent)
            if self._gripper_target is not None and self._fault is None:
                q_goal[6] = self._gripper_target
            qd: "list[float] | tuple[float, ...]" = _ZEROS7
        else:
            q_goal, qd = _floats(target[0]), _floats(target[1])
        lo, hi = self.config.gripper_range
        goal = [clip_float(x, a, b) for x, a, b in zip(q_goal, self._lower6, self._upper6)]
        goal.append(min(max(q_goal[6], lo), hi))
        # Rate limit the streamed position: no source can make a joint jump.
        period, vmax = self.period_s, self._vmax7_list
        q_out = [x + clip_float(g - x, -v * period, v * period) for x, g, v in zip(sent, goal, vmax)]
        qd_out = [clip_float(x, -v, v) for x, v in zip(qd, vmax)]
        self._sent_q = q_out
        # A hold repeats the same values every cycle: reuse that frame (compared bit for bit).
        key = _SENT_Q.pack(*q_out, *qd_out)
        last = self._stream_cmd
        if last is not None and last[0] == key:
            return last[1]
        b = _build_joint_cmd
        joints = tuple([b(0.0, qd_out[i], q_out[i], 0.0, 0.0) for i in range(7)])
        cmd = SendCmd(state=ArmFSM.JOINTCTRL, track=1, payload=JointCmds(joints))
        self._stream_cmd = (key, cmd)
        return cmd

    def _frame(self, now: float) -> SendCmd | None:
        if self._state is None:
            # Before the first state nothing can be commanded safely; INVALID asks for no change
            # and lets a controller that answers its sender learn where we are.
            return _plain_command(ArmFSM.INVALID, 0)
        requested = self._requested_fsm if self._requested_fsm is not None else (self.fsm or ArmFSM.PASSIVE)
        if self._fault is not None and self.fsm == ArmFSM.JOINTCTRL:
            requested = ArmFSM.JOINTCTRL  # hold
        if requested == ArmFSM.JOINTCTRL:
            frame = self._joint_frame(now)
            if self.fsm != ArmFSM.JOINTCTRL:
                frame = SendCmd(state=ArmFSM.JOINTCTRL, track=0, payload=frame.payload)
            return frame
        self._sent_q = None
        if requested in (ArmFSM.MOVEJ, ArmFSM.MOVEL, ArmFSM.MOVEC) and self._fsm_payload is not None:
            if self._move_seen:
                # The controller accepted the move; ask to come back to JOINTCTRL when done.
                return _plain_command(ArmFSM.JOINTCTRL, 0)
            return SendCmd(state=requested, track=0, payload=self._fsm_payload)
        if requested == ArmFSM.LOWCMD and self._low is not None:
            q, kp, kd = self._low
            joints = tuple(JointCmd(t=0.0, w=0.0, pos=float(q[i]) if i < 6 else -abs(float(q[6])), kp=float(kp[i]),
                                    kw=float(kd[i])) for i in range(7))  # fmt: skip
            return SendCmd(state=ArmFSM.LOWCMD, track=0, payload=JointCmds(joints))
        return _plain_command(requested, 0)

    def _cycle(self) -> None:
        now = self.clock.now()
        if self._watch_from is None:
            self._watch_from = now
        self._read_states(now)
        self._check_health(now)
        if self._fault is not None and not self._holding_for_fault:
            # Freeze where the arm was last told to be: the measured q may be stale, and going
            # back to it would itself be a motion.
            hold = self._sent_q if self._sent_q is not None else self._measured_q7()
            self._cancel_streams()
            self._hold_q = None if hold is None else hold.copy()
            self._holding_for_fault = True
        if self._requested_fsm in (ArmFSM.MOVEJ, ArmFSM.MOVEL, ArmFSM.MOVEC) and self.move_done:
            self._requested_fsm, self._fsm_payload = ArmFSM.JOINTCTRL, None
        frame = self._frame(now)
        if frame is not None:
            self._send(frame)

    def _send(self, frame: SendCmd) -> None:
        # The same (frozen) frame object is sent again while holding or outside JOINTCTRL.
        last, data = self._encoded
        if frame is not last:
            data = encode_send_cmd(frame)
            self._encoded = (frame, data)
        self.transport.send(data)
        self.stats.frames_sent += 1
        self.last_command = frame

    def _send_stop(self) -> None:
        """Hold: in JOINTCTRL re-send the last commanded position with zero velocity (the measured
        one if nothing was sent yet); in other FSM states keep the state."""
        self._cancel_streams()
        hold = self._sent_q if self._sent_q is not None else self._measured_q7()
        if hold is None:
            return
        if self.fsm == ArmFSM.JOINTCTRL or self._requested_fsm == ArmFSM.JOINTCTRL:
            self._hold_q = hold.copy()
            joints = tuple(JointCmd(pos=float(hold[i])) for i in range(7))
            self._send(SendCmd(state=ArmFSM.JOINTCTRL, track=1, payload=JointCmds(joints)))

    def _on_fault_cleared(self) -> None:
        now = self.clock.now()
        self._watch_from = now
        self._fsm_request_time = now
        self._holding_for_fault = False

    def close(self, stop_frames: int | None = None) -> None:
        super().close(self.config.stop_frames_on_close if stop_frames is None else stop_frames)
