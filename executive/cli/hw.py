"""`geff hw ...`: the day-one hardware check tool.

    geff hw b1 status [--remote HOST:PORT] [--local PORT] [--bind HOST]
    geff hw b1 walk --vx VX [--vy VY] [--wz WZ] --duration S
    geff hw z1 status | move --q q1,...,q6 [--gripper G] [--duration S] | passive
    geff hw sim b1|z1 --listen HOST:PORT [--duration S]

Defaults are the real addresses (B1 high level 192.168.123.220:8082 from local port 8090; Z1
controller 127.0.0.1:8071 from local port 8072). Point --remote at a stand-in started with
`geff hw sim` to try everything on one machine. State is printed as one JSON object.

The local socket binds the interface that routes to --remote (not every interface; --bind
0.0.0.0 asks for that) and accepts state frames only from --remote itself. Exit codes: 0 done,
1 the device failed or did not answer, 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

B1_REMOTE = "192.168.123.220:8082"
B1_LOCAL = 8090
Z1_REMOTE = "127.0.0.1:8071"
Z1_LOCAL = 8072


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    hw = subparsers.add_parser("hw", help="talk to the B1 / Z1 (or their stand-ins) directly")
    hw_sub = hw.add_subparsers(dest="hw_device", metavar="DEVICE")
    hw.set_defaults(func=lambda a: (hw.print_help(), 2)[1])

    b1 = hw_sub.add_parser("b1", help="the B1 base (high-level UDP)")
    b1_sub = b1.add_subparsers(dest="hw_action", metavar="ACTION")
    b1.set_defaults(func=lambda a: (b1.print_help(), 2)[1])
    status = b1_sub.add_parser("status", help="print the decoded state once (JSON); sends idle (mode 0) frames")
    _net(status, B1_REMOTE, B1_LOCAL)
    status.set_defaults(func=_b1_status)
    walk = b1_sub.add_parser("walk", help="stand, walk at a velocity for a while, stop and stand")
    _net(walk, B1_REMOTE, B1_LOCAL)
    walk.add_argument("--vx", type=float, default=0.0, help="forward m/s [-0.8, 1.2]")
    walk.add_argument("--vy", type=float, default=0.0, help="left m/s [-0.25, 0.25]")
    walk.add_argument("--wz", type=float, default=0.0, help="yaw rate rad/s [-0.75, 0.75]")
    walk.add_argument("--duration", type=float, required=True, help="seconds of walking (0, 60]")
    walk.set_defaults(func=_b1_walk)

    z1 = hw_sub.add_parser("z1", help="the Z1 arm (V2 SDK UDP to z1_controller)")
    z1_sub = z1.add_subparsers(dest="hw_action", metavar="ACTION")
    z1.set_defaults(func=lambda a: (z1.print_help(), 2)[1])
    zstatus = z1_sub.add_parser("status", help="print the decoded state once (JSON)")
    _net(zstatus, Z1_REMOTE, Z1_LOCAL)
    zstatus.set_defaults(func=_z1_status)
    move = z1_sub.add_parser("move", help="JOINTCTRL move along a jerk-limited trajectory")
    _net(move, Z1_REMOTE, Z1_LOCAL)
    move.add_argument("--q", required=True, help="six joint targets, rad, comma separated")
    move.add_argument("--gripper", type=float, default=None, help="gripper target rad in [-pi/2, 0] (negative open)")
    move.add_argument(
        "--duration", type=float, default=None, help="minimum duration s (default: as fast as the limits allow)"
    )
    move.set_defaults(func=_z1_move)
    passive = z1_sub.add_parser("passive", help="switch the arm to PASSIVE (motors off: support the arm!)")
    _net(passive, Z1_REMOTE, Z1_LOCAL)
    passive.set_defaults(func=_z1_passive)

    sim = hw_sub.add_parser("sim", help="run a controller stand-in on UDP (kinematic plant)")
    sim.add_argument("device", choices=("b1", "z1"))
    sim.add_argument("--listen", default=None, help="HOST:PORT (default 127.0.0.1:8082 for b1, 127.0.0.1:8071 for z1)")
    sim.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    sim.set_defaults(func=_sim)


def _net(parser: argparse.ArgumentParser, remote: str, local: int) -> None:
    parser.add_argument("--remote", default=remote, help=f"HOST:PORT of the controller (default {remote})")
    parser.add_argument("--local", type=int, default=local, help=f"local UDP port to bind (default {local}; 0 = any)")
    parser.add_argument(
        "--bind",
        default=None,
        metavar="HOST",
        help="local address to bind (default: the interface that reaches --remote; 0.0.0.0 = all)",
    )
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the first state (default 2)")


def _error(message: str, code: int = 1) -> int:
    """Print `message` (control characters escaped) and return `code` (2 = invalid input)."""
    from executive.cli.terminal import printable

    print(f"geff hw: {printable(message)}", file=sys.stderr)
    return code


def _print_json(data: dict[str, Any]) -> None:
    # allow_nan=False: NaN is not JSON; the drivers' plausibility filters keep it out of states.
    print(json.dumps(data, indent=2, allow_nan=False))


def _udp(args: argparse.Namespace, state_size: int):  # type: ignore[no-untyped-def]
    from drivers.transport import UdpTransport, interface_toward, parse_address

    remote = parse_address(args.remote)
    host = args.bind if args.bind is not None else interface_toward(remote)
    return UdpTransport((host, args.local), remote, frame_sizes=(state_size,))


def _wait(driver: Any, predicate: Any, timeout_s: float, stepping: bool = True) -> bool:
    """Poll `predicate` (stepping the driver at 500 Hz ourselves unless its thread runs)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if stepping:
            driver.step()
        if predicate():
            return True
        if driver.fault is not None:
            return False
        time.sleep(0.002)
    return predicate()


def _wait_first_state(driver: Any, timeout_s: float) -> bool:
    """Step until the first state arrives. The driver's normal state watchdog (100 ms) stays in
    force; only "never received" faults are forgiven until `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        driver.step()
        if driver.state is not None:
            return True
        if driver.fault is not None:
            driver.clear_fault()
        time.sleep(0.002)
    return False


# ------------------------------------------------------------------------------ B1


def _b1_json(base: Any) -> dict[str, Any]:
    from drivers.codecs.b1 import B1Mode

    raw = base.raw_state
    mode = int(raw.mode)
    return {
        "mode": mode,
        "mode_name": B1Mode(mode).name.lower() if mode in B1Mode._value2member_map_ else "unknown",
        "gait_type": int(raw.gait_type),
        "progress": raw.progress,
        "position": list(raw.position),
        "rpy": list(raw.imu.rpy),
        "velocity": list(raw.velocity),
        "yaw_speed": raw.yaw_speed,
        "body_height": raw.body_height,
        "foot_raise_height": raw.foot_raise_height,
        "soc": raw.bms.soc,
        "bms_current": raw.bms.current,
        "quaternion": list(raw.imu.quaternion),
        "gyroscope": list(raw.imu.gyroscope),
        "accelerometer": list(raw.imu.accelerometer),
        "imu_temperature": raw.imu.temperature,
        "foot_force": list(raw.foot_force),
        "foot_force_est": list(raw.foot_force_est),
        "range_obstacle": list(raw.range_obstacle),
        "motor_temperatures": [m.temperature for m in raw.motor_state[:12]],
        "crc": "encrypted" if raw.encrypted_crc else "plain",
    }


def _open_b1(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from drivers.b1 import B1Base
    from drivers.clock import WallClock
    from drivers.codecs.b1 import HIGH_STATE_SIZE

    return B1Base(_udp(args, HIGH_STATE_SIZE), WallClock())


def _b1_status(args: argparse.Namespace) -> int:
    try:
        base = _open_b1(args)
    except (OSError, ValueError) as exc:
        return _error(f"b1 status: {exc}")
    with base:
        if not _wait_first_state(base, args.timeout):
            return _error(f"b1 status: no HighState from {args.remote} within {args.timeout} s "
                          f"({base.frames_rejected} frames rejected)")  # fmt: skip
        _print_json(_b1_json(base))
    return 0


def _b1_walk(args: argparse.Namespace) -> int:
    from drivers.b1 import B1Base
    from drivers.codecs.b1 import B1Mode
    from drivers.messages import DriverError

    if not 0 < args.duration <= 60:
        return _error(f"b1 walk: --duration {args.duration} must be in (0, 60] s", 2)
    for name in ("vx", "vy", "wz"):
        if not math.isfinite(getattr(args, name)):
            return _error(f"b1 walk: --{name} {getattr(args, name)} is not a finite number", 2)
    try:
        base: B1Base = _open_b1(args)
    except (OSError, ValueError) as exc:
        return _error(f"b1 walk: {exc}")
    with base:
        if not _wait_first_state(base, args.timeout):
            return _error(f"b1 walk: no HighState from {args.remote} within {args.timeout} s "
                          f"({base.frames_rejected} frames rejected)")  # fmt: skip
        base.idle()
        if not _wait(base, lambda: base.mode_reached, 3.0):
            return _error(f"b1 walk: the B1 did not report a stand (mode {base.state.mode})")
        base.walk()
        if not _wait(base, lambda: base.mode_reached, 2.0):
            mode = base.state.mode if base.state is not None else "none"
            base.idle()
            return _error(f"b1 walk: the B1 did not report WALK (reported mode {mode}, fault {base.fault}); "
                          "nothing streamed")  # fmt: skip
        base.start()
        try:
            out = base.set_velocity(args.vx, args.vy, args.wz)
            if out.clamped:
                lim = base.config.limits
                print(f"geff hw: b1 walk: request ({args.vx}, {args.vy}, {args.wz}) clamped to "
                      f"({out.vx}, {out.vy}, {out.wz}) (ranges vx {lim.vx}, vy {lim.vy}, wz {lim.wz})",
                      file=sys.stderr)  # fmt: skip
            end = time.monotonic() + args.duration
            while time.monotonic() < end:
                if base.state is None or base.state.mode != B1Mode.WALK:
                    base.safe_stop("the B1 left WALK while walking")
                    return _error(f"b1 walk: stopped: the B1 reported mode {base.state and base.state.mode} "
                                  "instead of WALK")  # fmt: skip
                base.set_velocity(args.vx, args.vy, args.wz)
                time.sleep(0.02)
            base.set_velocity(0.0, 0.0, 0.0)
            time.sleep(0.3)
            base.idle()
            _wait(base, lambda: base.mode_reached and base.state.mode == B1Mode.IDLE, 2.0, stepping=False)
        except DriverError as exc:
            return _error(f"b1 walk: stopped: {exc}")
        if base.fault is not None:
            return _error(f"b1 walk: stopped: {base.fault}")
        _print_json(_b1_json(base))
    return 0


# ------------------------------------------------------------------------------ Z1


def _z1_json(arm: Any) -> dict[str, Any]:
    from drivers.codecs.z1 import ArmFSM

    s = arm.state
    fsm = int(s.fsm)
    return {
        "state": fsm,
        "state_name": ArmFSM(fsm).name if fsm in ArmFSM._value2member_map_ else "unknown",
        "q": s.q.tolist(),
        "dq": s.dq.tolist(),
        "tau": s.tau.tolist(),
        "gripper_q": s.gripper_q,
        "gripper_tau": s.gripper_tau,
        "temperatures": s.temperatures.tolist(),
        "motor_errors": s.motor_errors.tolist(),
        "connection": s.connection.tolist(),
        "cartesian": list(s.cartesian),
        "fault": None if arm.fault is None else str(arm.fault),
    }


def _open_z1(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from drivers.clock import WallClock
    from drivers.codecs.z1 import RECV_STATE_SIZE
    from drivers.z1 import Z1Arm, Z1Config

    return Z1Arm(_udp(args, RECV_STATE_SIZE), WallClock(), Z1Config())


def _z1_connect(args: argparse.Namespace, what: str):  # type: ignore[no-untyped-def]
    arm = _open_z1(args)
    if not _wait_first_state(arm, args.timeout):
        arm.close()
        raise OSError(
            f"z1 {what}: no RecvState from {args.remote} within {args.timeout} s "
            f"({arm.frames_rejected} frames rejected)"
        )
    return arm


def _z1_status(args: argparse.Namespace) -> int:
    try:
        arm = _z1_connect(args, "status")
    except (OSError, ValueError) as exc:
        return _error(str(exc))
    with arm:
        _print_json(_z1_json(arm))
    return 0


def _z1_passive(args: argparse.Namespace) -> int:
    try:
        arm = _z1_connect(args, "passive")
    except (OSError, ValueError) as exc:
        return _error(str(exc))
    with arm:
        arm.passive()
        if not _wait(arm, lambda: arm.fsm_confirmed, 2.0):
            return _error(f"z1 passive: not confirmed ({arm.fault or arm.fsm})")
        _print_json(_z1_json(arm))
    return 0


def parse_joint_list(text: str) -> list[float]:
    """ "q1,...,q6" -> six floats; ValueError naming the bad item."""
    items = [t.strip() for t in text.split(",")]
    if len(items) != 6:
        raise ValueError(f"--q: need 6 comma-separated values, got {len(items)} ({text!r})")
    out = []
    for i, item in enumerate(items):
        try:
            out.append(float(item))
        except ValueError:
            raise ValueError(f"--q: item {i + 1} ({item!r}) is not a number") from None
    return out


def _z1_move(args: argparse.Namespace) -> int:
    import numpy as np

    from drivers.messages import DriverError
    from drivers.z1_model import ARM_LOWER, ARM_UPPER
    from motion.trajectory import rest_to_rest

    try:
        target = np.array(parse_joint_list(args.q))
    except ValueError as exc:
        return _error(f"z1 move: {exc}", 2)
    bad = [i for i in range(6) if not ARM_LOWER[i] <= target[i] <= ARM_UPPER[i]]
    if bad:
        i = bad[0]
        return _error(
            f"z1 move: --q joint{i + 1} = {target[i]} rad outside [{ARM_LOWER[i]:.4f}, {ARM_UPPER[i]:.4f}]", 2
        )
    if args.gripper is not None and not -np.pi / 2 <= args.gripper <= 0.0:
        return _error(f"z1 move: --gripper {args.gripper} outside [-pi/2, 0] rad (negative = open)", 2)
    if args.duration is not None and not 0 < args.duration <= 60:
        return _error(f"z1 move: --duration {args.duration} must be in (0, 60] s", 2)
    try:
        arm = _z1_connect(args, "move")
    except (OSError, ValueError) as exc:
        return _error(str(exc))
    with arm:
        try:
            arm.joint_ctrl()
            if not _wait(arm, lambda: arm.fsm_confirmed, 2.0):
                return _error(f"z1 move: JOINTCTRL not confirmed ({arm.fault or arm.fsm})")
            # A check tool moves at half the Z1's speed.
            trajectory = rest_to_rest(arm.state.q, target, speed_scale=0.5, min_duration=args.duration)
            arm.start()
            if args.gripper is not None:
                arm.set_gripper(args.gripper)
            arm.follow(trajectory)
            ok = _wait(arm, lambda: arm.trajectory_done, trajectory.duration + 2.0, stepping=False)
            time.sleep(0.2)
        except DriverError as exc:
            return _error(f"z1 move: {exc}")
        if arm.fault is not None or not ok:
            return _error(f"z1 move: stopped: {arm.fault or 'trajectory did not finish'}")
        _print_json(_z1_json(arm))
    return 0


# ------------------------------------------------------------------------------ stand-ins


def _sim(args: argparse.Namespace) -> int:
    from drivers.transport import parse_address
    from sim.standins import B1HighLevelController, Z1Controller

    listen = args.listen or ("127.0.0.1:8082" if args.device == "b1" else "127.0.0.1:8071")
    try:
        address = parse_address(listen)
        cls = B1HighLevelController if args.device == "b1" else Z1Controller
        controller = cls.over_udp(address)
    except (OSError, ValueError) as exc:
        return _error(f"sim {args.device}: {exc}")
    controller.start()
    host, port = controller.transport.local_address  # type: ignore[attr-defined]
    print(f"geff hw sim {args.device}: listening on {host}:{port} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        if args.duration is None:
            while True:
                time.sleep(0.5)
        else:
            time.sleep(max(args.duration, 0.0))
    except KeyboardInterrupt:
        pass
    finally:
        controller.close()
    return 0
