"""Z1Arm against the Z1 controller stand-in: FSM confirmation, trajectory streaming, limits,
gripper, holds, faults, fault injection, and interop over real UDP on 127.0.0.1."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from drivers_lockstep import DT, LockStep, RecordingTransport

from drivers.clock import SimClock, WallClock
from drivers.codecs.z1 import ArmFSM, Connection, MotorError, decode_send_cmd
from drivers.messages import DriverFaultError, FaultKind, JointTrajectory, LimitError, ModeError
from drivers.transport import UdpTransport, memory_pair
from drivers.transport_faults import FaultConfig, FaultyTransport
from drivers.z1 import Z1Arm, Z1Config
from drivers.z1_model import ARM_MAX_VELOCITY, ARM_UPPER
from sim.kinematic_plant import KinematicArmPlant
from sim.standins import Z1Controller, Z1ControllerConfig

Q0 = np.array([0.0, 1.0, -1.2, 0.3, 0.0, 0.0, -0.2])


@pytest.fixture
def sim_clock() -> SimClock:
    return SimClock()


def make(clock: SimClock, *, faults: FaultConfig | None = None, seed: int = 0, config: Z1Config | None = None,
         controller_config: Z1ControllerConfig | None = None) -> LockStep:  # fmt: skip
    a, b = memory_pair()
    driver_side = a if faults is None else FaultyTransport(a, clock, tx=faults, rx=faults, seed=seed)
    wire = RecordingTransport(driver_side, clock)
    plant = KinematicArmPlant(Q0)
    return LockStep(clock, Z1Arm(wire, clock, config), Z1Controller(b, plant, clock, controller_config), plant, wire)


def ramp(q_start: np.ndarray, q_end: np.ndarray, duration: float, n: int = 200) -> JointTrajectory:
    """A smooth (cosine) joint move with consistent velocities."""
    t = np.linspace(0.0, duration, n)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)
    sd = 0.5 * np.pi / duration * np.sin(np.pi * t / duration)
    return JointTrajectory(t, q_start + np.outer(s, q_end - q_start), np.outer(sd, q_end - q_start))


def in_jointctrl(rig: LockStep) -> None:
    rig.tick(2)
    rig.driver.joint_ctrl()
    rig.tick(3)
    assert rig.driver.fsm == ArmFSM.JOINTCTRL and rig.driver.fsm_confirmed


def sent(rig: LockStep):  # type: ignore[no-untyped-def]
    return [(t, decode_send_cmd(f)) for t, f in rig.wire.sent]


def test_fsm_change_is_confirmed_from_state(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.tick(2)
    assert rig.driver.fsm == ArmFSM.PASSIVE
    rig.driver.joint_ctrl()
    assert rig.driver.requested_fsm == ArmFSM.JOINTCTRL and not rig.driver.fsm_confirmed
    rig.tick(3)
    assert rig.driver.fsm_confirmed and rig.controller.fsm == ArmFSM.JOINTCTRL
    rig.driver.passive()
    rig.tick(3)
    assert rig.driver.fsm == ArmFSM.PASSIVE and rig.driver.fsm_confirmed


def test_lowcmd_only_from_passive(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    with pytest.raises(ModeError, match="PASSIVE"):
        rig.driver.low_cmd()
    rig.driver.passive()
    rig.tick(3)
    rig.driver.low_cmd()
    rig.tick(3)
    assert rig.driver.fsm == ArmFSM.LOWCMD
    cmd = rig.driver.last_command
    assert cmd.state == ArmFSM.LOWCMD and cmd.payload.joints[0].kp == 20.0 and cmd.payload.joints[6].pos <= 0


def test_unconfirmed_fsm_change_is_a_controller_fault(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.tick(2)
    rig.controller.faults.ignore_commands = True
    rig.driver.joint_ctrl()
    rig.run_for(1.1)
    assert rig.driver.fault is not None and rig.driver.fault.kind == FaultKind.CONTROLLER
    assert "JOINTCTRL" in rig.driver.fault.detail


def test_follow_streams_q_and_qd_and_reaches_the_goal(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    goal = np.array([0.5, 1.4, -1.0, 0.0, 0.3, -0.4])
    traj = ramp(Q0[:6], goal, 1.0)
    rig.driver.follow(traj)
    assert rig.driver.following
    n0 = len(rig.wire.sent)
    rig.run_for(1.1)
    assert rig.driver.trajectory_done and not rig.driver.following
    np.testing.assert_allclose(rig.driver.state.q, goal, atol=1e-5)
    frames = [c for _, c in sent(rig)[n0:]]
    assert all(c.state == ArmFSM.JOINTCTRL and c.track == 1 for c in frames)
    # The stream is the trajectory sampled every cycle: positions and velocities both.
    mid = frames[250].payload.joints
    q_mid, qd_mid, _ = traj.sample(250 * DT)
    np.testing.assert_allclose([j.pos for j in mid[:6]], q_mid, atol=2e-6)
    np.testing.assert_allclose([j.w for j in mid[:6]], qd_mid, atol=2e-6)


def test_follow_enters_jointctrl_first_then_starts_the_clock(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.tick(2)
    assert rig.driver.fsm == ArmFSM.PASSIVE
    goal = Q0[:6] + 0.2
    rig.driver.follow(ramp(Q0[:6], goal, 0.5))
    rig.tick(3)
    assert rig.driver.fsm == ArmFSM.JOINTCTRL and rig.driver.following
    rig.run_for(0.6)
    np.testing.assert_allclose(rig.driver.state.q, goal, atol=1e-5)


def test_follow_refuses_out_of_limit_trajectories_with_where(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    bad = Q0[:6].copy()
    bad[1] = ARM_UPPER[1] + 0.1
    with pytest.raises(LimitError, match=r"sample \d+ joint2"):
        rig.driver.follow(ramp(Q0[:6], bad, 1.0))
    fast = ramp(Q0[:6], Q0[:6] + np.array([2.0, 0, 0, 0, 0, 0]), 0.3)
    with pytest.raises(LimitError, match="joint1 qd"):
        rig.driver.follow(fast)
    far = ramp(Q0[:6] + 0.3, Q0[:6] + 0.4, 1.0)
    with pytest.raises(LimitError, match="starts 0.300 rad"):
        rig.driver.follow(far)
    assert not rig.driver.following
    with pytest.raises(LimitError, match="gripper"):
        t = np.array([0.0, 1.0])
        rig.driver.follow(JointTrajectory(t, np.tile(Q0[:6], (2, 1)), np.zeros((2, 6)), np.array([-0.1, 0.2])))


def test_streamed_targets_are_rate_limited_and_go_stale_into_a_hold(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    target = Q0[:6].copy()
    target[0] = 1.0  # 1 rad away: the driver may not jump there
    rig.driver.set_joint_target(target)
    n0 = len(rig.wire.sent)
    rig.tick(10)
    q_sent = [c.payload.joints[0].pos for _, c in sent(rig)[n0 - 1 :]]
    steps = np.abs(np.diff(q_sent))
    assert np.all(steps <= ARM_MAX_VELOCITY[0] * DT * (1 + 1e-6)) and steps.max() > 0
    rig.run_for(0.3)  # past command_timeout_s: hold where the stream was
    held = rig.driver.last_command.payload.joints[0].pos
    rig.run_for(0.2)
    assert rig.driver.last_command.payload.joints[0].pos == pytest.approx(held)
    assert rig.driver.stats.command_timeouts == 1
    assert held < 1.0  # the stale stream did not complete the jump


def test_gripper_limits_and_motion(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    for bad in (0.1, -1.6, math.nan):
        with pytest.raises(LimitError, match="negative = open"):
            rig.driver.set_gripper(bad)
    rig.driver.set_gripper(-1.0)
    rig.run_for(0.5)
    assert rig.driver.state.gripper_q == pytest.approx(-1.0, abs=1e-5)


def test_stop_holds_the_current_position(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    rig.driver.follow(ramp(Q0[:6], Q0[:6] + 0.5, 1.0))
    rig.run_for(0.4)
    rig.driver.stop()
    q_stop = rig.driver.state.q.copy()
    rig.run_for(0.5)
    assert not rig.driver.following
    np.testing.assert_allclose(rig.driver.state.q, q_stop, atol=0.01)  # within the cycles in flight


def test_motor_error_bits_fault_and_hold(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    rig.driver.follow(ramp(Q0[:6], Q0[:6] + 0.5, 1.0))
    rig.run_for(0.3)
    rig.controller.faults.motor_error[2] = int(MotorError.OVERHEAT)
    rig.tick(5)  # debounced over three frames (the protocol has no checksum)
    fault = rig.driver.fault
    assert fault is not None and fault.kind == FaultKind.MOTOR_ERROR and "joint 3" in fault.detail
    q_fault = rig.driver.state.q.copy()
    rig.run_for(0.3)
    np.testing.assert_allclose(rig.driver.state.q, q_fault, atol=0.01)
    with pytest.raises(DriverFaultError):
        rig.driver.follow(ramp(rig.driver.state.q, Q0[:6], 1.0))
    rig.driver.stop()  # allowed while faulted


@pytest.mark.parametrize(
    "inject,kind",
    [
        (lambda f: f.connection.__setitem__(4, Connection.DISCONNECTED), FaultKind.DISCONNECTED),
        (lambda f: f.connection.__setitem__(0, Connection.CRC_ERROR), FaultKind.DISCONNECTED),
        (lambda f: f.temperature.__setitem__(1, 95), FaultKind.OVER_TEMPERATURE),
        (lambda f: setattr(f, "silent", True), FaultKind.STATE_TIMEOUT),
    ],
    ids=["disconnected", "crc_error", "over_temperature", "silent"],
)
def test_injected_faults_surface(sim_clock: SimClock, inject, kind: FaultKind) -> None:  # type: ignore[no-untyped-def]
    rig = make(sim_clock)
    in_jointctrl(rig)
    inject(rig.controller.faults)
    rig.run_for(0.15)
    assert rig.driver.fault is not None and rig.driver.fault.kind == kind
    assert all(c.state == ArmFSM.JOINTCTRL for _, c in sent(rig)[-10:])  # holding, not passive


def test_stale_state_hold_goes_out_within_two_cycles(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    rig.driver.follow(ramp(Q0[:6], Q0[:6] + 0.5, 1.0))
    rig.run_for(0.2)
    rig.controller.faults.silent = True
    t_last = rig.driver.state.stamp
    rig.run_for(0.2)
    timeout = t_last + 0.1
    frames = [(t, c.payload.joints[0].pos) for t, c in sent(rig) if t > timeout]
    first_hold = next(t for (t, q), (_, q2) in zip(frames, frames[1:]) if q == q2)
    assert first_hold <= timeout + 2 * DT + 1e-9
    assert len({q for t, q in frames if t >= first_hold}) == 1


def test_a_single_corrupted_error_frame_does_not_stop_the_arm(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    rig.controller.faults.motor_error[3] = 0x04
    rig.tick(2)  # two frames with the error bit: below the debounce of three
    rig.controller.faults.clear()
    rig.tick(5)
    assert rig.driver.fault is None


def test_clear_fault_after_the_cause_is_gone(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    in_jointctrl(rig)
    rig.controller.faults.motor_error[0] = 0x01
    rig.tick(5)
    assert rig.driver.fault is not None
    rig.controller.faults.clear()
    rig.tick(2)
    rig.driver.clear_fault()
    rig.tick(2)
    assert rig.driver.fault is None
    rig.driver.follow(ramp(rig.driver.state.q, Q0[:6] + 0.1, 0.5))


@pytest.mark.parametrize("seed", [4, 5])
def test_ten_percent_drops_delays_duplicates_corruption(sim_clock: SimClock, seed: int) -> None:
    faults = FaultConfig(drop=0.1, delay=0.1, duplicate=0.1, corrupt=0.1, delay_s=(0.002, 0.01))
    rig = make(sim_clock, faults=faults, seed=seed)
    rig.tick(5)
    rig.driver.joint_ctrl()
    rig.run_for(0.1)
    goal = np.array([0.3, 1.2, -1.0, 0.1, 0.2, 0.1])
    rig.driver.follow(ramp(rig.driver.state.q, goal, 1.0))
    rig.run_for(1.2)
    assert rig.driver.fault is None and rig.driver.trajectory_done
    # Z1 frames carry no checksum, so corrupted ones are caught only by size/head; positions
    # must still converge because each cycle re-sends the whole target.
    np.testing.assert_allclose(rig.plant.joint_positions()[:6], goal, atol=2e-3)
    assert rig.driver.stats.frames_rejected > 0  # implausible (corrupted) state frames were caught


def test_lock_step_over_real_udp_loopback(sim_clock: SimClock) -> None:
    ctrl_udp = UdpTransport(("127.0.0.1", 0), reply_to_sender=True, frame_sizes=(147,))
    arm_udp = UdpTransport(("127.0.0.1", 0), ctrl_udp.local_address, frame_sizes=(208,))
    plant = KinematicArmPlant(Q0)
    arm = Z1Arm(arm_udp, sim_clock, Z1Config(state_timeout_s=1.0, fsm_timeout_s=5.0))
    controller = Z1Controller(ctrl_udp, plant, sim_clock)

    def tick() -> None:
        sim_clock.advance(DT)
        arm.step()
        controller.step()
        plant.advance(DT)

    try:
        deadline = time.monotonic() + 5.0
        while arm.state is None:
            assert time.monotonic() < deadline
            tick()
        arm.joint_ctrl()
        while not arm.fsm_confirmed:
            assert time.monotonic() < deadline
            tick()
        goal = Q0[:6] + 0.1
        arm.follow(ramp(arm.state.q, goal, 0.4))
        while not (arm.trajectory_done and np.allclose(arm.state.q, goal, atol=1e-4)):
            assert time.monotonic() < deadline, arm.state
            tick()
        assert arm.fault is None
    finally:
        arm.close()
        controller.close()


def test_threaded_arm_and_threaded_stand_in_over_udp() -> None:
    controller = Z1Controller.over_udp(("127.0.0.1", 0), plant=KinematicArmPlant(Q0)).start()
    address = controller.transport.local_address  # type: ignore[attr-defined]
    arm = Z1Arm(UdpTransport(("127.0.0.1", 0), address), WallClock(), Z1Config(state_timeout_s=2.0, fsm_timeout_s=5.0))
    goal = Q0[:6] + np.array([0.2, 0.1, 0.0, 0.0, -0.1, 0.3])
    with arm.start():
        deadline = time.monotonic() + 10.0
        while arm.state is None:
            assert time.monotonic() < deadline, "no Z1 state over UDP"
            time.sleep(0.005)
        arm.joint_ctrl()
        while not arm.fsm_confirmed:
            assert time.monotonic() < deadline
            time.sleep(0.005)
        arm.follow(ramp(arm.state.q, goal, 0.3))
        while not (arm.trajectory_done and np.allclose(arm.state.q, goal, atol=1e-3)):
            assert time.monotonic() < deadline, f"{arm.state}, fault {arm.fault}"
            time.sleep(0.005)
        assert arm.fault is None
    controller.close()


def test_joint_trajectory_validates_and_samples() -> None:
    with pytest.raises(ValueError, match="strictly increase"):
        JointTrajectory(np.array([0.0, 0.0]), np.zeros((2, 6)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match=r"\(3, 6\)"):
        JointTrajectory(np.array([0.0, 1.0, 2.0]), np.zeros((3, 5)), np.zeros((3, 6)))
    traj = ramp(np.zeros(6), np.ones(6), 1.0, n=11)
    q, qd, g = traj.sample(0.5)
    np.testing.assert_allclose(q, 0.5, atol=1e-3)
    np.testing.assert_allclose(qd, 0.5 * np.pi, atol=1e-2)
    assert g is None
    q_end, qd_end, _ = traj.sample(5.0)
    np.testing.assert_allclose(q_end, 1.0) and np.testing.assert_allclose(qd_end, 0.0)
    assert traj.q.flags.writeable is False
    hold = JointTrajectory.hold(np.ones(6), gripper=-0.5)
    assert hold.duration == 0.0 and hold.sample(1.0)[2] == -0.5


def test_move_j_runs_on_the_controller_and_reports_done(sim_clock: SimClock) -> None:
    goal = np.array([0.3, 1.2, -1.0, 0.2, 0.1, 0.0])
    config = Z1ControllerConfig(posture_to_q=lambda posture, q_now: goal if posture[3] > 0 else None)
    rig = make(sim_clock, controller_config=config)
    with pytest.raises(ModeError, match="JOINTCTRL first"):
        rig.tick(2)
        rig.driver.move_j((0.0, 0.3, 0.0, 0.4, 0.0, 0.3), gripper=-0.5, max_speed=1.0)
    in_jointctrl(rig)
    with pytest.raises(LimitError, match="max_speed"):
        rig.driver.move_j((0.0, 0.3, 0.0, 0.4, 0.0, 0.3), max_speed=5.0)
    rig.driver.move_j((0.0, 0.3, 0.0, 0.4, 0.0, 0.3), gripper=-0.5, max_speed=1.0)
    rig.tick(3)
    assert rig.driver.fsm == ArmFSM.MOVEJ and not rig.driver.move_done
    frames = [c for _, c in sent(rig)[-3:]]
    assert any(c.state == ArmFSM.MOVEJ and c.payload.max_speed == 1.0 for c in frames)
    rig.run_for(2.0)
    assert rig.driver.move_done and rig.driver.fsm == ArmFSM.JOINTCTRL and rig.driver.fault is None
    np.testing.assert_allclose(rig.driver.state.q, goal, atol=1e-5)
    assert rig.driver.state.gripper_q == pytest.approx(-0.5, abs=1e-5)
    # Holding afterwards, in JOINTCTRL, at the goal.
    rig.run_for(0.2)
    np.testing.assert_allclose(rig.driver.state.q, goal, atol=1e-5)
