"""B1Base against the B1 high-level controller stand-in: modes, clamping, odometry, watchdogs,
faults, fault injection, and interop over real UDP on 127.0.0.1."""

from __future__ import annotations

import math
import time

import pytest
from drivers_lockstep import DT, LockStep, RecordingTransport

from drivers.b1 import B1Base, B1Config
from drivers.clock import SimClock, WallClock
from drivers.codecs.b1 import B1Mode, decode_high_cmd
from drivers.messages import DriverError, DriverFaultError, FaultKind, LimitError, ModeError
from drivers.transport import UdpTransport, memory_pair
from drivers.transport_faults import FaultConfig, FaultyTransport
from sim.kinematic_plant import KinematicBasePlant
from sim.standins import B1ControllerConfig, B1HighLevelController


@pytest.fixture
def sim_clock() -> SimClock:
    return SimClock()


def make(clock: SimClock, *, faults: FaultConfig | None = None, seed: int = 0, config: B1Config | None = None,
         controller_config: B1ControllerConfig | None = None) -> LockStep:  # fmt: skip
    a, b = memory_pair()
    driver_side = a if faults is None else FaultyTransport(a, clock, tx=faults, rx=faults, seed=seed)
    wire = RecordingTransport(driver_side, clock)
    plant = KinematicBasePlant()
    driver = B1Base(wire, clock, config)
    controller = B1HighLevelController(b, plant, clock, controller_config)
    return LockStep(clock, driver, controller, plant, wire)


def sent_cmds(rig: LockStep):  # type: ignore[no-untyped-def]
    return [(t, decode_high_cmd(f)) for t, f in rig.wire.sent]


def test_walk_forward_moves_the_odometry(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.tick()
    assert rig.driver.state is None  # the reply to the first command is read in the next cycle
    rig.tick()
    assert rig.driver.state is not None and rig.driver.state.mode == B1Mode.IDLE
    for _ in range(500):  # 1 s at 0.5 m/s
        rig.driver.set_velocity(0.5, 0.0, 0.0)
        rig.tick()
    state = rig.driver.state
    assert rig.driver.mode_reached and state.mode == B1Mode.WALK
    assert 0.35 < state.x < 0.5 and abs(state.y) < 1e-9  # lagged start, then 0.5 m/s
    assert state.vx == pytest.approx(0.5, abs=0.01)
    assert rig.driver.fault is None and rig.driver.stats.frames_rejected == 0


def test_turning_reports_yaw_and_stays_on_the_circle(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    for _ in range(1000):
        rig.driver.set_velocity(0.0, 0.0, 0.5)
        rig.tick()
    # State is sampled before the plant advances and read by the driver one cycle later: two cycles behind.
    assert rig.driver.state.yaw == pytest.approx(rig.plant.pose()[2], abs=2 * 0.5 * DT * 1.01)
    assert rig.driver.state.wz == pytest.approx(0.5, abs=0.01)


def test_velocity_is_clamped_to_b1_ranges_and_reported(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    out = rig.driver.set_velocity(3.0, -1.0, 2.0)
    assert (out.vx, out.vy, out.wz) == (1.2, -0.25, 0.75) and out.clamped
    assert not rig.driver.set_velocity(0.5, 0.1, -0.3).clamped
    rig.driver.set_velocity(-5.0, 0.0, 0.0)
    rig.tick()
    cmd = decode_high_cmd(rig.wire.sent[-1][1])
    assert cmd.mode == B1Mode.WALK and cmd.velocity[0] == pytest.approx(-0.8)
    assert rig.driver.stats.clamped == 2


def test_non_finite_velocity_is_refused_and_nothing_changes(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    with pytest.raises(LimitError, match="vy"):
        rig.driver.set_velocity(0.1, math.nan, 0.0)
    rig.tick()
    assert decode_high_cmd(rig.wire.sent[-1][1]).mode == B1Mode.IDLE


def test_modes_and_body_pose_are_confirmed_from_state(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    for request, mode in ((rig.driver.stand_down, B1Mode.STAND_DOWN), (rig.driver.stand_up, B1Mode.STAND_UP),
                          (rig.driver.damping, B1Mode.DAMPING), (rig.driver.recovery, B1Mode.RECOVERY),
                          (rig.driver.walk, B1Mode.WALK), (rig.driver.idle, B1Mode.IDLE)):  # fmt: skip
        request()
        assert not rig.driver.mode_reached or mode == B1Mode.IDLE
        rig.tick(2)
        assert rig.driver.mode_reached and rig.driver.state.mode == mode
    pose = rig.driver.set_body_pose(body_height=-0.5, roll=0.1, pitch=-0.2, yaw=0.3)
    assert pose[0] == -0.16 and pose[1:] == (0.1, -0.2, 0.3)
    rig.tick(2)
    cmd = decode_high_cmd(rig.wire.sent[-1][1])
    assert cmd.mode == B1Mode.FORCE_STAND and cmd.euler == pytest.approx((0.1, -0.2, 0.3))
    assert 0.58 - 0.16 < rig.driver.state.body_height < 0.58  # the body sinks at 0.2 m/s, not at once
    rig.tick(450)  # 0.9 s
    assert rig.driver.state.body_height == pytest.approx(0.58 - 0.16)


def test_walking_returns_a_raised_body_to_its_nominal_height(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.driver.set_body_pose(body_height=0.16)
    rig.tick(450)
    assert rig.driver.state.body_height == pytest.approx(0.58 + 0.16)
    rig.driver.set_velocity(0.2, 0.0, 0.0)
    rig.tick(2)
    assert decode_high_cmd(rig.wire.sent[-1][1]).body_height == 0.0
    rig.tick(450)
    assert rig.driver.state.body_height == pytest.approx(0.58)


def test_stale_command_becomes_zero_velocity_within_two_cycles(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.tick()
    rig.driver.set_velocity(0.6, 0.0, 0.2)
    t_cmd = sim_clock.now()
    rig.run_for(0.4)
    frames = sent_cmds(rig)
    moving = [t for t, c in frames if c.velocity[0] > 0]
    stopped = [t for t, c in frames if t > t_cmd and c.velocity == (0.0, 0.0) and c.yaw_speed == 0.0]
    timeout = t_cmd + 0.2
    assert max(moving) <= timeout + 1e-9  # never moving after the timeout
    assert stopped and stopped[0] <= timeout + 2 * DT + 1e-9  # the stop frame within two cycles
    assert all(c.mode == B1Mode.WALK for t, c in frames if t > timeout)  # mode kept, zero velocity
    assert rig.driver.velocity_stale and rig.driver.stats.command_timeouts == 1
    assert rig.driver.fault is None
    rig.driver.set_velocity(0.3, 0.0, 0.0)
    assert not rig.driver.velocity_stale


def test_stale_state_raises_a_fault_and_stops_within_two_cycles(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    for _ in range(100):
        rig.driver.set_velocity(0.5, 0.0, 0.0)
        rig.tick()
    rig.controller.faults.silent = True
    t_last_state = rig.driver.state.stamp
    for _ in range(100):
        try:
            rig.driver.set_velocity(0.5, 0.0, 0.0)
        except DriverFaultError:
            pass
        rig.tick()
    fault = rig.driver.fault
    assert fault is not None and fault.kind == FaultKind.STATE_TIMEOUT and "b1" in str(fault)
    timeout = t_last_state + 0.1
    frames = sent_cmds(rig)
    stops = [t for t, c in frames if t > timeout and c.velocity == (0.0, 0.0) and c.mode == B1Mode.IDLE]
    assert stops and stops[0] <= timeout + 2 * DT + 1e-9
    assert all(c.velocity == (0.0, 0.0) for t, c in frames if t > timeout + 2 * DT)
    assert fault.stamp <= timeout + 2 * DT + 1e-9
    with pytest.raises(DriverFaultError) as info:
        rig.driver.set_velocity(0.1, 0.0, 0.0)
    assert info.value.fault is fault


def test_fault_clears_once_state_flows_again(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.tick()
    rig.controller.faults.silent = True
    rig.run_for(0.2)
    assert rig.driver.fault is not None
    rig.driver.clear_fault()
    rig.tick()
    assert rig.driver.fault is None  # fresh grace period after clearing
    rig.run_for(0.2)
    assert rig.driver.fault is not None  # still silent: latched again
    rig.controller.faults.silent = False
    rig.driver.clear_fault()
    rig.run_for(0.2)
    assert rig.driver.fault is None
    rig.driver.set_velocity(0.2, 0.0, 0.0)


def test_a_frozen_state_repeated_unchanged_is_stale_after_the_state_timeout(sim_clock: SimClock) -> None:
    # The HighState has no frame counter: a frame repeated byte for byte is no news.
    rig = make(sim_clock)
    rig.tick()
    rig.controller.faults.frozen = True
    rig.run_for(0.09)
    assert rig.driver.fault is None
    rig.run_for(0.02)
    fault = rig.driver.fault
    assert fault is not None and fault.kind == FaultKind.STATE_TIMEOUT and "repeating" in fault.detail


def test_a_standing_stand_in_is_not_stale(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.run_for(4.0)  # nothing commanded, nothing moves: the frame counter still advances
    assert rig.driver.fault is None


def test_no_state_ever_is_a_fault(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.controller.faults.silent = True
    rig.run_for(0.102)
    assert rig.driver.fault is not None and "never received" in rig.driver.fault.detail


def test_safe_stop_sends_a_stop_frame_at_once(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.driver.set_velocity(0.5, 0.0, 0.0)
    rig.tick(10)
    n = len(rig.wire.sent)
    rig.driver.safe_stop("operator")
    assert len(rig.wire.sent) == n + 1
    stop = decode_high_cmd(rig.wire.sent[-1][1])
    assert stop.velocity == (0.0, 0.0) and stop.mode == B1Mode.IDLE
    assert rig.driver.fault.kind == FaultKind.SAFE_STOP and "operator" in rig.driver.fault.detail


def test_a_lying_robot_must_stand_up_before_walking(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.driver.stand_down()
    with pytest.raises(ModeError, match="stand_up"):
        rig.driver.set_velocity(0.3, 0.0, 0.0)
    rig.driver.stand_up()
    rig.tick(2)
    assert rig.driver.set_velocity(0.3, 0.0, 0.0).vx == 0.3


def test_stop_never_makes_a_lying_robot_stand(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.driver.stand_down()
    rig.tick()
    rig.driver.safe_stop()
    assert decode_high_cmd(rig.wire.sent[-1][1]).mode == B1Mode.STAND_DOWN


def test_close_sends_stop_frames_and_refuses_more(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    rig.driver.set_velocity(0.5, 0.0, 0.0)
    rig.tick()
    n = len(rig.wire.sent)
    rig.driver.close()
    tail = [decode_high_cmd(f) for _, f in rig.wire.sent[n:]]
    assert len(tail) == 5 and all(c.velocity == (0.0, 0.0) and c.mode == B1Mode.IDLE for c in tail)
    with pytest.raises(DriverError):
        rig.driver.step()
    with pytest.raises(DriverError, match="closed"):
        rig.driver.set_velocity(0.1, 0, 0)


def test_context_manager_stops_on_exception(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    with pytest.raises(RuntimeError):
        with rig.driver as base:
            base.set_velocity(0.4, 0.0, 0.0)
            rig.tick()
            raise RuntimeError("skill crashed")
    last = decode_high_cmd(rig.wire.sent[-1][1])
    assert last.velocity == (0.0, 0.0)
    assert rig.driver.fault.kind == FaultKind.SAFE_STOP and "skill crashed" in rig.driver.fault.detail


def test_encrypted_crc_state_frames_are_accepted(sim_clock: SimClock) -> None:
    rig = make(sim_clock, controller_config=B1ControllerConfig(encrypted_crc=True, soc=55))
    rig.tick(3)
    assert rig.driver.state.soc == 55 and rig.driver.stats.frames_rejected == 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ten_percent_drops_delays_duplicates_corruption_keep_it_walking(sim_clock: SimClock, seed: int) -> None:
    faults = FaultConfig(drop=0.1, delay=0.1, duplicate=0.1, corrupt=0.1, delay_s=(0.002, 0.01))
    rig = make(sim_clock, faults=faults, seed=seed)
    for _ in range(1000):  # 2 s at 0.4 m/s
        rig.driver.set_velocity(0.4, 0.0, 0.0)
        rig.tick()
    assert rig.driver.fault is None
    assert rig.driver.stats.frames_rejected > 10  # corrupted state frames were caught by the CRC
    assert rig.controller.commands_rejected > 10  # and corrupted commands at the controller
    assert 0.6 < rig.plant.pose()[0] < 0.8
    assert rig.driver.state.x == pytest.approx(rig.plant.pose()[0], abs=0.02)
    # When the stream stalls the stop still goes out (through the faulty link) on time.
    t_cmd = sim_clock.now()
    rig.run_for(0.3)
    sent = sent_cmds(rig)
    assert all(c.velocity == (0.0, 0.0) for t, c in sent if t > t_cmd + 0.2 + 1e-9)
    assert any(t <= t_cmd + 0.2 + 2 * DT + 1e-9 and c.velocity == (0.0, 0.0) for t, c in sent if t > t_cmd)


def test_control_loop_refuses_a_sim_clock(sim_clock: SimClock) -> None:
    rig = make(sim_clock)
    with pytest.raises(DriverError, match="lock-step"):
        rig.driver.start()


def test_lock_step_over_real_udp_loopback(sim_clock: SimClock) -> None:
    controller_udp = UdpTransport(("127.0.0.1", 0), reply_to_sender=True, frame_sizes=(145,))
    driver_udp = UdpTransport(("127.0.0.1", 0), controller_udp.local_address, frame_sizes=(1139,))
    plant = KinematicBasePlant()
    driver = B1Base(driver_udp, sim_clock, B1Config(state_timeout_s=1.0))
    controller = B1HighLevelController(controller_udp, plant, sim_clock)
    try:
        for _ in range(250):
            sim_clock.advance(DT)
            driver.set_velocity(0.5, 0.0, 0.0)
            driver.step()
            controller.step()
            plant.advance(DT)
        deadline = time.monotonic() + 2.0
        while driver.state is None or driver.state.x < 0.05:
            assert time.monotonic() < deadline, "no state over UDP"
            sim_clock.advance(DT)
            driver.step()
            controller.step()
            plant.advance(DT)
        assert driver.state.mode == B1Mode.WALK and driver.fault is None
        assert controller.commands_received > 200
    finally:
        driver.close()
        controller.close()


def test_threaded_driver_and_threaded_stand_in_over_udp() -> None:
    controller = B1HighLevelController.over_udp(("127.0.0.1", 0)).start()
    address = controller.transport.local_address  # type: ignore[attr-defined]
    base = B1Base(UdpTransport(("127.0.0.1", 0), address), WallClock(), B1Config(state_timeout_s=2.0))
    with base.start():
        deadline = time.monotonic() + 10.0
        while base.state is None or base.state.x < 0.05:
            assert time.monotonic() < deadline, f"no progress over UDP: {base.state}, fault {base.fault}"
            base.set_velocity(0.5, 0.0, 0.0)
            time.sleep(0.01)
        assert base.fault is None and base.state.mode == B1Mode.WALK
    # close() sent stop frames: the stand-in sees zero velocity.
    deadline = time.monotonic() + 5.0
    while controller.last_command.velocity != (0.0, 0.0):
        assert time.monotonic() < deadline, "stop frames never reached the stand-in"
        time.sleep(0.01)
    controller.close()


def test_fault_injected_lock_step_runs_are_reproducible() -> None:
    def run(seed: int) -> list[bytes]:
        clock = SimClock()
        faults = FaultConfig(drop=0.1, delay=0.1, duplicate=0.1, corrupt=0.1)
        rig = make(clock, faults=faults, seed=seed)
        for i in range(300):
            rig.driver.set_velocity(0.4, 0.0, 0.2 if i > 150 else 0.0)
            rig.tick()
        return [f for _, f in rig.wire.sent] + [repr(rig.driver.state).encode()]

    assert run(11) == run(11)
    assert run(11) != run(12)
