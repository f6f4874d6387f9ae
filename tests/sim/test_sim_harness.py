"""The lock-step harness: drivers over in-memory transports drive the MuJoCo robot, deterministically."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from drivers.messages import JointTrajectory
from sim.harness import CYCLE_S, SimHarness


def _frame_hash(frame) -> str:
    return hashlib.sha256(frame.rgb.tobytes() + frame.depth.tobytes() + frame.segmentation.ids.tobytes()).hexdigest()


def _drive(h: SimHarness, seconds: float = 1.0) -> list[str]:
    h.base.stand_up()
    h.step(0.1)
    h.base.walk()
    hashes = []
    for _ in range(int(seconds / 0.2)):
        h.base.set_velocity(0.5, 0.0, 0.3)
        h.step(0.2)
        hashes.append(_frame_hash(h.head_camera.capture()))
    return hashes


def test_velocity_commands_through_the_b1_driver_move_the_simulated_body():
    with SimHarness("kitchen", image_size=(64, 48)) as h:
        x0, y0, _ = h.ground_truth.base_pose()
        _drive(h, 1.0)
        x, y, yaw = h.ground_truth.base_pose()
        moved = np.hypot(x - x0, y - y0)
        assert 0.2 < moved < 0.5 + 0.05  # 0.5 m/s for 1 s, less the controller's lag
        state = h.base.state
        assert state is not None and h.base.fault is None
        # The driver's odometry is the simulated body's pose (one cycle old at most).
        assert (state.x, state.y) == pytest.approx((x, y), abs=0.01)
        assert state.yaw == pytest.approx(yaw, abs=0.01)


def test_a_joint_trajectory_through_the_z1_driver_moves_the_simulated_arm():
    with SimHarness("lab", image_size=(32, 24)) as h:
        h.arm.joint_ctrl()
        assert h.run_until(lambda: h.arm.fsm_confirmed, timeout=1.0)
        q0 = np.asarray(h.arm.state.q)
        goal = np.array([0.4, 0.8, -0.8, 0.2, 0.1, 0.3])
        times = np.array([0.0, 1.5])
        traj = JointTrajectory(times=times, q=np.vstack([q0, goal]), qd=np.zeros((2, 6)), gripper=np.array([0.0, -0.6]))
        h.arm.follow(traj)
        assert h.run_until(lambda: h.arm.trajectory_done, timeout=3.0)
        h.step(0.5)
        assert np.allclose(h.world.arm_q()[:6], goal, atol=0.02)
        assert h.world.arm_q()[6] == pytest.approx(-0.6, abs=0.02)
        assert np.allclose(h.arm.state.q, h.world.arm_q()[:6], atol=0.01)


def test_same_seed_same_frames_and_states_different_seed_different_noise():
    runs = []
    for seed in (3, 3, 4):
        with SimHarness("lab", seed=seed, image_size=(80, 60)) as h:
            frames = _drive(h, 0.6)
            runs.append((frames, hashlib.sha256(h.state_digest()).hexdigest()))
    assert runs[0] == runs[1]
    assert runs[0][1] == runs[2][1]  # physics does not depend on the camera seed
    assert runs[0][0] != runs[2][0]  # the noise does


def test_time_advances_in_whole_cycles_and_carries_the_remainder():
    with SimHarness("office", image_size=(32, 24)) as h:
        t0 = h.clock.now()
        h.step(0.001)
        assert h.clock.now() == pytest.approx(t0)
        h.step(0.001)
        assert h.clock.now() == pytest.approx(t0 + CYCLE_S)
        h.step(0.1)
        assert h.clock.now() == pytest.approx(t0 + 0.102)
        assert h.world.time == pytest.approx(h.clock.now(), abs=1e-9)
        frame = h.head_camera.capture()
        assert frame.stamp == pytest.approx(h.clock.now())


def test_run_until_reports_a_timeout():
    with SimHarness("office", image_size=(32, 24)) as h:
        t0 = h.clock.now()
        assert not h.run_until(lambda: False, timeout=0.1)
        assert h.clock.now() == pytest.approx(t0 + 0.1, abs=CYCLE_S)


def test_a_silent_b1_controller_trips_the_drivers_watchdog_and_the_base_stops():
    with SimHarness("kitchen", image_size=(32, 24)) as h:
        h.base.walk()
        h.base.set_velocity(0.5, 0, 0)
        h.step(0.5)
        h.b1_controller.faults.silent = True
        h.step(0.5)
        assert h.base.fault is not None
        h.step(0.5)
        assert abs(h.world.base_velocity()[0]) < 0.02


QUICK_CHANGES = """
name: quick
bounds: [[0, 0], [4, 4]]
robot_start: [1, 1, 0]
receptacles: [{name: t, kind: table, label: table, pose: [3, 3, 0], size: [1, 0.6, 0.7]}]
objects: [{name: late_mug, template: mug, on: t, appear_at: 0.4}]
people: [{name: walker, waypoints: [[0.5, 3.5], [3.5, 3.5]], speed: 1.0, start_time: 0.2}]
"""


def test_scene_changes_and_people_happen_on_simulated_time():
    from sim.world_spec import parse_world

    with SimHarness(parse_world(QUICK_CHANGES), image_size=(32, 24)) as h:
        assert not h.ground_truth.object_present("late_mug")
        h.step(0.3)
        assert not h.ground_truth.object_present("late_mug")
        assert h.ground_truth.people()["walker"] == pytest.approx((0.5 + 0.1, 3.5), abs=0.01)
        h.step(0.2)
        assert h.ground_truth.object_present("late_mug")
        assert h.ground_truth.object_pose("late_mug")[:3, 3] == pytest.approx((3, 3, 0.7), abs=0.01)


def test_a_coarser_control_period_runs_the_same_robot():
    with SimHarness("kitchen", image_size=(32, 24), control_period=0.01) as h:
        assert h.control_period == 0.01
        _drive(h, 1.0)
        x, y, _ = h.ground_truth.base_pose()
        assert 0.2 < np.hypot(x - 5.0, y - 2.0) < 0.55
        assert h.base.fault is None and h.world.time == pytest.approx(h.clock.now())
    with pytest.raises(ValueError, match="multiple of"):
        SimHarness("kitchen", control_period=0.003)


def test_ground_truth_reports_the_world_state_for_tests_only():
    with SimHarness("parking_lot", image_size=(48, 36), camera_noise=False) as h:
        gt = h.ground_truth
        assert set(gt.object_names()) == {"trunk_cart", "picnic_cart", "tv_remote", "toy_car"}
        assert gt.object_label("trunk_cart") == "cart"
        assert gt.ground_under_robot() == "road"  # start (2.0, 1.5): past the sidewalk
        assert gt.held() is None and gt.contacts() == [] and gt.collided_with("base") == set()
        tcp = gt.tcp_pose()
        assert tcp.shape == (4, 4) and 0.6 < tcp[2, 3] < 1.2
        frame = h.head_camera.capture()
        ids = [int(i) for i in np.unique(frame.segmentation.ids) if i >= 0]
        instances = {gt.segment_instance(i) for i in ids}
        assert "region2" in instances or "region0" in instances  # lawn / road patches are labelled too
        assert all(frame.segmentation.labels[i][0] for i in ids)


def test_a_procedural_world_runs_in_the_harness():
    with SimHarness("procedural:11", image_size=(32, 24)) as h:
        h.step(0.2)
        assert h.ground_truth.object_names()
        assert h.head_camera.capture().depth.shape == (24, 32)


def test_a_grasp_through_the_z1_driver_shows_in_the_gripper_reading(table_world):
    from conftest import solve_ik
    from scipy.spatial.transform import Rotation

    with SimHarness(table_world, image_size=(32, 24)) as h:
        h.step(0.3)
        block = h.ground_truth.object_pose("block")[:3, 3]
        R = Rotation.from_euler("YX", [45, 90], degrees=True).as_matrix()
        target = block + np.array([0.0, 0.018, 0.015])
        q_pre = solve_ik(h.world, target - 0.12 * R[:, 0], R, np.array([0, 2.0, -1.2, -0.5, 0, 1.57]))
        q_at = solve_ik(h.world, target, R, q_pre)
        q_up = solve_ik(h.world, target + np.array([0, 0, 0.15]), R, q_at)
        h.arm.joint_ctrl()
        assert h.run_until(lambda: h.arm.fsm_confirmed, timeout=1.0)
        q0 = np.asarray(h.arm.state.q)
        # pre-grasp (open), push in, close, lift: one trajectory, gripper on its own channel
        times = np.array([0.0, 2.0, 3.0, 4.0, 5.5])
        qs = np.vstack([q0, q_pre, q_at, q_at, q_up])
        grip = np.array([0.0, -1.3, -1.3, 0.0, 0.0])
        h.arm.follow(JointTrajectory(times=times, q=qs, qd=np.zeros((5, 6)), gripper=grip))
        assert h.run_until(lambda: h.arm.trajectory_done, timeout=8.0)
        h.step(0.5)
        held = h.ground_truth.held()
        assert held is not None and held.instance == "block"
        assert h.ground_truth.object_pose("block")[2, 3] > block[2] + 0.1
        # What a skill can see without ground truth: the gripper stalled open and loaded.
        state = h.arm.state
        assert state.gripper_q < -0.03 and state.gripper_tau > 1.0
