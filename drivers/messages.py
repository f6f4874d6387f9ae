"""Message types shared by drivers and their users: robot states, faults, trajectories.

These are the driver-level (decoded, SI, numpy) views; the wire-level dataclasses live in
``drivers.codecs``. Skills and guards read `B1State` / `Z1State`, check `DriverFault`, and hand
`JointTrajectory` objects to `Z1Arm.follow`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


class FaultKind(enum.Enum):
    """Why a driver stopped."""

    STATE_TIMEOUT = "state_timeout"  # no valid state frame for longer than the state timeout
    MOTOR_ERROR = "motor_error"  # a motor reported error bits
    DISCONNECTED = "disconnected"  # a motor reported itself disconnected / CRC errors on its bus
    OVER_TEMPERATURE = "over_temperature"
    CONTROLLER = "controller"  # the controller refused or lost the requested mode
    EXCEPTION = "exception"  # the driver's own loop raised
    SAFE_STOP = "safe_stop"  # a caller asked for a safe stop


@dataclass(frozen=True)
class DriverFault:
    """A latched fault: what, when (s on the driver's clock), and a human-readable detail."""

    kind: FaultKind
    detail: str
    stamp: float
    device: str = ""

    def __str__(self) -> str:
        where = f"{self.device}: " if self.device else ""
        return f"{where}{self.kind.value} at t={self.stamp:.3f}s: {self.detail}"


class DriverError(RuntimeError):
    """Base of the driver errors callers may catch."""


class DriverFaultError(DriverError):
    """Raised by a command while the driver holds a fault; `.fault` says which."""

    def __init__(self, fault: DriverFault) -> None:
        super().__init__(str(fault))
        self.fault = fault


class LimitError(DriverError, ValueError):
    """A command outside the hardware limits that the driver refuses (no motion happens)."""


class ModeError(DriverError):
    """A requested mode/FSM change that is not allowed from the current one."""


@dataclass(frozen=True)
class VelocityCommand:
    """What `B1Base.set_velocity` actually commands after clamping (m/s, m/s, rad/s, body frame)."""

    vx: float
    vy: float
    wz: float
    requested: tuple[float, float, float]

    @property
    def clamped(self) -> bool:
        return (self.vx, self.vy, self.wz) != self.requested


@dataclass(frozen=True)
class B1State:
    """Decoded B1 state at `stamp` (s, driver clock).

    x, y, yaw: odometry pose in `odom` (m, m, rad; yaw from the IMU rpy). vx, vy: body-frame
    velocity (m/s); wz: yaw rate (rad/s). mode: B1Mode value. soc: battery %. imu_quaternion
    (w, x, y, z), imu_gyroscope (rad/s), imu_accelerometer (m/s^2), rpy (rad). foot_force: raw
    sensor units, legs FR, FL, RR, RL. body_height: m (as reported).
    """

    stamp: float
    mode: int
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    wz: float
    body_height: float
    soc: int
    rpy: tuple[float, float, float]
    imu_quaternion: tuple[float, float, float, float]
    imu_gyroscope: tuple[float, float, float]
    imu_accelerometer: tuple[float, float, float]
    foot_force: tuple[int, int, int, int]
    gait_type: int = 0
    progress: float = 0.0


@dataclass(frozen=True)
class Z1State:
    """Decoded Z1 state at `stamp` (s, driver clock).

    fsm: ArmFSM value. q, dq, tau: joints 1..6 (rad, rad/s, N m). gripper_q / gripper_dq /
    gripper_tau: the gripper joint (rad, negative open). temperatures, motor_errors,
    connection: (7, 2) int arrays, one row per joint (6 = gripper), one column per motor.
    cartesian: (roll, pitch, yaw, x, y, z) of the flange as reported by the controller.
    """

    stamp: float
    fsm: int
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau: NDArray[np.float64]
    gripper_q: float
    gripper_dq: float
    gripper_tau: float
    temperatures: NDArray[np.int64] = field(repr=False)
    motor_errors: NDArray[np.int64] = field(repr=False)
    connection: NDArray[np.int64] = field(repr=False)
    cartesian: tuple[float, ...] = (0.0,) * 6


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A sampled joint trajectory for the Z1's six joints, optionally with the gripper.

    times: (N,) s from the trajectory's start, strictly increasing, times[0] == 0.
    q: (N, 6) rad; qd: (N, 6) rad/s; gripper: (N,) rad in [-pi/2, 0] or None (keep the current).
    `sample(t)` interpolates with cubic Hermite splines (q and qd are consistent by construction,
    so position and velocity stay continuous); before 0 it holds the first sample, after the end
    the last (with zero velocity).
    """

    times: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    gripper: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64)
        q = np.asarray(self.q, dtype=np.float64)
        qd = np.asarray(self.qd, dtype=np.float64)
        n = times.shape[0] if times.ndim == 1 else -1
        if n < 1:
            raise ValueError(f"JointTrajectory.times: need a non-empty 1-D array, got shape {times.shape}")
        if q.shape != (n, 6) or qd.shape != (n, 6):
            raise ValueError(f"JointTrajectory: q and qd must be ({n}, 6), got {q.shape} and {qd.shape}")
        if abs(times[0]) > 1e-12 or np.any(np.diff(times) <= 0):
            raise ValueError("JointTrajectory.times: must start at 0 and strictly increase")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ValueError("JointTrajectory: times, q and qd must be finite")
        gripper = None
        if self.gripper is not None:
            gripper = np.asarray(self.gripper, dtype=np.float64)
            if gripper.shape != (n,) or not np.all(np.isfinite(gripper)):
                raise ValueError(f"JointTrajectory.gripper: need ({n},) finite values, got {gripper.shape}")
        for name, value in (("times", times), ("q", q), ("qd", qd), ("gripper", gripper)):
            if value is not None:
                value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @classmethod
    def hold(cls, q: NDArray[np.floating], gripper: float | None = None) -> "JointTrajectory":
        """A one-sample trajectory that holds `q` (and the gripper)."""
        q = np.asarray(q, dtype=np.float64).reshape(1, 6)
        return cls(np.zeros(1), q, np.zeros((1, 6)), None if gripper is None else np.array([gripper]))

    def sample(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64], float | None]:
        """(q (6,), qd (6,), gripper or None) at time `t` s."""
        times = self.times
        if t <= 0.0 or len(times) == 1:
            i = 0 if t <= 0.0 else len(times) - 1
            return self.q[i].copy(), (self.qd[i].copy() if t <= 0.0 and len(times) > 1 else np.zeros(6)), self._grip(i)
        if t >= times[-1]:
            return self.q[-1].copy(), np.zeros(6), self._grip(len(times) - 1)
        i = int(np.searchsorted(times, t, side="right")) - 1
        h = times[i + 1] - times[i]
        s = (t - times[i]) / h
        q0, q1, v0, v1 = self.q[i], self.q[i + 1], self.qd[i] * h, self.qd[i + 1] * h
        s2, s3 = s * s, s * s * s
        q = (2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * v1
        dq = ((6 * s2 - 6 * s) * q0 + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * q1 + (3 * s2 - 2 * s) * v1) / h
        grip = None
        if self.gripper is not None:
            grip = float(self.gripper[i] + s * (self.gripper[i + 1] - self.gripper[i]))
        return q, dq, grip

    def _grip(self, i: int) -> float | None:
        return None if self.gripper is None else float(self.gripper[i])
