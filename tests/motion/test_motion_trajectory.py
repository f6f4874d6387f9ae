"""ruckig time parameterisation: limits on every sample, exact waypoints, straight segments."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers import z1_model
from drivers.messages import JointTrajectory
from motion.trajectory import TrajectoryError, TrajectoryLimits, rest_to_rest, time_parameterize

configs = st.tuples(*[st.floats(float(lo), float(hi)) for lo, hi in zip(z1_model.ARM_LOWER, z1_model.ARM_UPPER)]).map(
    np.array
)
paths = st.lists(configs, min_size=2, max_size=4).map(np.array)


@settings(max_examples=25, deadline=None)
@given(path=paths, scale=st.sampled_from([1.0, 0.5, 0.2]))
def test_samples_respect_the_z1_limits(path: np.ndarray, scale: float) -> None:
    traj = time_parameterize(path, speed_scale=scale)
    assert isinstance(traj, JointTrajectory)
    limits = TrajectoryLimits().scaled(scale)
    dt = np.diff(traj.times)
    assert np.allclose(dt[:-1], 1 / 500.0)
    assert np.all(np.abs(traj.qd) <= limits.max_velocity)
    accel = np.diff(traj.qd, axis=0) / dt[:, None]
    assert np.all(np.abs(accel[:-1]) <= limits.max_acceleration * (1 + 1e-6))
    assert np.all(traj.q >= z1_model.ARM_LOWER) and np.all(traj.q <= z1_model.ARM_UPPER)
    np.testing.assert_allclose(traj.q[0], path[0], atol=1e-9)
    np.testing.assert_allclose(traj.q[-1], path[-1], atol=1e-9)
    assert np.all(traj.qd[0] == 0) and np.all(traj.qd[-1] == 0)


@settings(max_examples=15, deadline=None)
@given(path=paths)
def test_motion_stays_on_the_checked_segments(path: np.ndarray) -> None:
    traj = time_parameterize(path)
    for q in traj.q[::10]:
        # distance from q to the nearest segment of the path
        best = np.inf
        for a, b in zip(path[:-1], path[1:]):
            d = b - a
            s = 0.0 if d @ d == 0 else np.clip((q - a) @ d / (d @ d), 0, 1)
            best = min(best, np.linalg.norm(q - (a + s * d)))
        assert best < 1e-6


def test_passes_waypoints_at_rest() -> None:
    path = np.array([[0.0, 1.0, -1.0, 0, 0, 0], [0.5, 1.5, -1.0, 0, 0, 0], [0.5, 1.5, -0.5, 0.5, 0, 0]])
    traj = time_parameterize(path, gripper=-0.3)
    i = int(np.argmin(np.linalg.norm(traj.q - path[1], axis=1)))
    assert np.linalg.norm(traj.q[i] - path[1]) < 1e-4 and np.max(np.abs(traj.qd[i])) < 0.02
    assert traj.gripper is not None and np.all(traj.gripper == -0.3)


def test_slower_scale_takes_longer() -> None:
    path = np.array([[0.0, 1.0, -1.0, 0, 0, 0], [1.0, 2.0, -2.0, 0.5, 0.5, 1.0]])
    assert time_parameterize(path, speed_scale=0.5).duration > 1.5 * time_parameterize(path).duration


def test_single_configuration_is_a_hold() -> None:
    traj = time_parameterize(np.zeros((1, 6)))
    assert traj.duration == 0.0 and np.all(traj.q == 0)


def test_bad_paths_are_rejected_with_the_waypoint() -> None:
    with pytest.raises(TrajectoryError, match="waypoint 1"):
        time_parameterize(np.array([[0.0, 1, -1, 0, 0, 0], [0.0, -1, -1, 0, 0, 0]]))
    with pytest.raises(TrajectoryError, match=r"\(K, 6\)"):
        time_parameterize(np.zeros((3, 5)))
    with pytest.raises(TrajectoryError, match="not finite"):
        time_parameterize(np.array([[0.0, 1, -1, 0, 0, np.nan]]))
    with pytest.raises(TrajectoryError, match="speed_scale"):
        time_parameterize(np.zeros((2, 6)), speed_scale=1.5)
    with pytest.raises(TrajectoryError, match="exceeds"):
        time_parameterize(np.zeros((2, 6)), limits=TrajectoryLimits(max_velocity=np.full(6, 9.0)))


@settings(max_examples=20, deadline=None)
@given(
    q0=configs,
    q1=configs,
    scale=st.sampled_from([1.0, 0.5]),
    min_duration=st.one_of(st.none(), st.floats(0.5, 20.0)),
)
def test_a_rest_to_rest_move_lasts_at_least_its_minimum_and_ends_at_rest_on_the_goal(
    q0: np.ndarray, q1: np.ndarray, scale: float, min_duration: float | None
) -> None:
    traj = rest_to_rest(q0, q1, speed_scale=scale, min_duration=min_duration)
    free = time_parameterize(np.stack([q0, q1]), speed_scale=scale)
    assert traj.duration >= (max(min_duration or 0.0, free.duration) if free.duration > 0 else 0.0) - 2e-3
    assert np.all(np.abs(traj.qd) <= TrajectoryLimits().scaled(scale).max_velocity)
    np.testing.assert_allclose(traj.q[-1], q1, atol=1e-9)
    assert np.all(traj.qd[-1] == 0)
