"""Time-parameterise joint paths into jerk-limited Z1 trajectories with ruckig.

Each straight segment of the path (as the planner checked it) becomes one rest-to-rest ruckig
trajectory with phase synchronisation: all six joints share one time-scaled profile, so the arm
moves exactly along the checked straight line in joint space. Segments are joined at rest.
Blending through waypoints would be shorter but leaves the checked segments; the community
ruckig has no offline intermediate-waypoint support, and simplified OMPL paths have few
waypoints, so the stops cost little. Collinear waypoints are merged first.

Limits (rad/s, rad/s^2, rad/s^3) default to `drivers.z1_model` (velocity from the URDF;
acceleration and jerk are that module's stated assumptions), scaled by `speed_scale`. Output
is the driver's `drivers.messages.JointTrajectory`, sampled at `rate_hz` (500 Hz, the Z1
driver's rate), last sample at rest on the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import ruckig
from numpy.typing import NDArray

from drivers import z1_model
from drivers.messages import JointTrajectory

CONTROL_RATE_HZ = 500.0
_ROUND_OFF = 0.999  # keeps sampled values strictly inside the driver's limit checks


class TrajectoryError(ValueError):
    """Bad path or limits for time parameterisation; the message says which and where."""


@dataclass(frozen=True)
class TrajectoryLimits:
    """Per-joint limits (6,) each: velocity rad/s, acceleration rad/s^2, jerk rad/s^3."""

    max_velocity: NDArray[np.float64] = field(default_factory=lambda: z1_model.ARM_MAX_VELOCITY.copy())
    max_acceleration: NDArray[np.float64] = field(default_factory=lambda: z1_model.ARM_MAX_ACCELERATION.copy())
    max_jerk: NDArray[np.float64] = field(default_factory=lambda: z1_model.ARM_MAX_JERK.copy())

    def scaled(self, speed_scale: float) -> "TrajectoryLimits":
        """Velocity scaled by `speed_scale`, acceleration by its square, jerk by its cube
        (the same motion, slowed down uniformly)."""
        if not 0 < speed_scale <= 1:
            raise TrajectoryError(f"speed_scale: need 0 < s <= 1, got {speed_scale}")
        s = float(speed_scale)
        return TrajectoryLimits(self.max_velocity * s, self.max_acceleration * s**2, self.max_jerk * s**3)

    def check(self) -> None:
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.shape != (6,) or not np.all(np.isfinite(v)) or not np.all(v > 0):
                raise TrajectoryError(f"TrajectoryLimits.{name}: need 6 positive finite values, got {v!r}")
        if np.any(self.max_velocity > z1_model.ARM_MAX_VELOCITY):
            raise TrajectoryError(
                f"TrajectoryLimits.max_velocity: {self.max_velocity} exceeds the Z1's {z1_model.ARM_MAX_VELOCITY}"
            )


def _clean_path(path: NDArray[np.floating]) -> NDArray[np.float64]:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 6 or len(p) < 1:
        raise TrajectoryError(f"path: need (K, 6) joint waypoints, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise TrajectoryError(f"path: waypoint {int(np.argwhere(~np.isfinite(p))[0, 0])} is not finite")
    for k, q in enumerate(p):
        if not z1_model.within_arm_limits(q, tol=1e-9):
            raise TrajectoryError(f"path: waypoint {k} {np.round(q, 4).tolist()} is outside the joint limits")
    keep = [p[0]]
    for q in p[1:]:
        if np.max(np.abs(q - keep[-1])) > 1e-9:
            keep.append(q)
    # Drop interior waypoints lying on the straight line between their neighbours.
    out = [keep[0]]
    for k in range(1, len(keep) - 1):
        a, b, c = out[-1], keep[k], keep[k + 1]
        u, v = b - a, c - b
        if not np.allclose(u / np.linalg.norm(u), v / np.linalg.norm(v), atol=1e-9):
            out.append(b)
    if len(keep) > 1:
        out.append(keep[-1])
    return np.array(out)


def segment_trajectory(q0: NDArray[np.float64], q1: NDArray[np.float64], limits: TrajectoryLimits) -> ruckig.Trajectory:
    """The time-optimal, phase-synchronised rest-to-rest ruckig trajectory q0 -> q1."""
    otg = ruckig.Ruckig(6)
    inp = ruckig.InputParameter(6)
    inp.current_position = list(map(float, q0))
    inp.current_velocity = [0.0] * 6
    inp.current_acceleration = [0.0] * 6
    inp.target_position = list(map(float, q1))
    inp.target_velocity = [0.0] * 6
    inp.target_acceleration = [0.0] * 6
    inp.max_velocity = list(map(float, limits.max_velocity * _ROUND_OFF))
    inp.max_acceleration = list(map(float, limits.max_acceleration * _ROUND_OFF))
    inp.max_jerk = list(map(float, limits.max_jerk * _ROUND_OFF))
    inp.synchronization = ruckig.Synchronization.Phase
    traj = ruckig.Trajectory(6)
    result = otg.calculate(inp, traj)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        # Phase sync can fail for some inputs; time sync still ends together (path may bow).
        inp.synchronization = ruckig.Synchronization.Time
        result = otg.calculate(inp, traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise TrajectoryError(f"ruckig could not compute {q0} -> {q1}: {result}")
    return traj


def time_parameterize(
    path: NDArray[np.floating],
    limits: TrajectoryLimits | None = None,
    speed_scale: float = 1.0,
    rate_hz: float = CONTROL_RATE_HZ,
    gripper: float | None = None,
) -> JointTrajectory:
    """Jerk-limited trajectory through the (K, 6) joint `path` (rad), sampled at `rate_hz`,
    holding the gripper at `gripper` rad (or leaving it alone if None)."""
    limits = (limits or TrajectoryLimits()).scaled(speed_scale)
    limits.check()
    if not rate_hz > 0:
        raise TrajectoryError(f"rate_hz: need > 0, got {rate_hz}")
    if gripper is not None and not (z1_model.GRIPPER_LOWER <= gripper <= z1_model.GRIPPER_UPPER):
        raise TrajectoryError(f"gripper: {gripper} rad outside [{z1_model.GRIPPER_LOWER}, 0]")
    p = _clean_path(path)
    segments = [segment_trajectory(a, b, limits) for a, b in zip(p[:-1], p[1:])]
    starts = np.cumsum([0.0] + [s.duration for s in segments])
    total = float(starts[-1])
    dt = 1.0 / rate_hz
    n = int(np.ceil(total / dt - 1e-9)) + 1
    times = np.arange(n) * dt
    if len(times) > 1:
        times[-1] = max(total, times[-2] + 1e-9)  # the last sample lands on the goal
    q = np.empty((len(times), 6))
    qd = np.zeros((len(times), 6))
    seg = 0
    for i, t in enumerate(times):
        if not segments:
            q[i] = p[0]
            continue
        while seg < len(segments) - 1 and t > starts[seg + 1]:
            seg += 1
        pos, vel, _ = segments[seg].at_time(min(t - starts[seg], segments[seg].duration))
        q[i], qd[i] = pos, vel
    q[-1], qd[-1] = p[-1], 0.0
    q = np.clip(q, z1_model.ARM_LOWER, z1_model.ARM_UPPER)
    g = None if gripper is None else np.full(len(times), float(gripper))
    return JointTrajectory(times=times, q=q, qd=qd, gripper=g)


def rest_to_rest(
    q0: NDArray[np.floating],
    q1: NDArray[np.floating],
    speed_scale: float = 1.0,
    min_duration: float | None = None,
    rate_hz: float = CONTROL_RATE_HZ,
) -> JointTrajectory:
    """One jerk-limited move from rest at `q0` to rest at `q1` (rad), lasting at least
    `min_duration` s: the limits are slowed uniformly (v by s, a by s², j by s³ scales the
    time by exactly 1/s) until it does."""
    path = np.stack([np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)])
    trajectory = time_parameterize(path, speed_scale=speed_scale, rate_hz=rate_hz)
    if min_duration and 0 < trajectory.duration < min_duration:
        slower = speed_scale * trajectory.duration / float(min_duration)
        trajectory = time_parameterize(path, speed_scale=slower * _ROUND_OFF, rate_hz=rate_hz)
    return trajectory
