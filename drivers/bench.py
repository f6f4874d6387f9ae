"""`geff bench drivers [--duration S] [--samples N] [--realtime PRIO]`: codec speed and the 500 Hz
loop over UDP.

Prints one JSON object. Codec times are medians over `--samples` single calls, in µs.
The loop part runs a real `B1Base` on its own thread (wall clock, 2 ms period) against a
HighState responder thread over 127.0.0.1 for `--duration` seconds and reports the loop's
cycle periods (p50/p99/max, ms), its jitter against the 2 ms target, cycles missed and frames
lost in either direction. It runs twice, back to back in this process: first on ordinary
threads (`ordinary`, the baseline), then with the loop and the responder (which stands in for
the B1's own controller, a real-time computer of its own) under SCHED_FIFO at `--realtime`
where permitted (`loop_*`, `loop_realtime`; drivers/realtime.py). `--realtime 0`: ordinary only.
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
from typing import Any, Callable

import numpy as np

from drivers.b1 import B1Base, B1Config
from drivers.clock import WallClock
from drivers.codecs import b1, gom8010, mit, z1
from drivers.realtime import request_realtime
from drivers.transport import UdpTransport


def _median_us(fn: Callable[[], object], samples: int) -> float:
    times = []
    for _ in range(samples):
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1000.0


def codec_timings(samples: int) -> dict[str, float]:
    cmd = b1.HighCmd(mode=b1.B1Mode.WALK, gait_type=1, velocity=(0.5, 0.1), yaw_speed=0.3)
    cmd_frame = b1.encode_high_cmd(cmd)
    state = b1.HighState(mode=2, position=(1.0, 2.0, 0.0), velocity=(0.5, 0.0, 0.0))
    state_frame = b1.encode_high_state(state)
    joints = z1.JointCmds(tuple(z1.JointCmd(pos=0.1 * i, w=0.01 * i) for i in range(7)))
    z1_cmd = z1.SendCmd(state=z1.ArmFSM.JOINTCTRL, track=1, payload=joints)
    z1_state_frame = z1.encode_recv_state(z1.RecvState(state=2))
    go_cmd = gom8010.GoCommand(1, 1, 0.5, 1.0, 2.0, 0.5, 0.1)
    go_reply = gom8010.encode_reply(gom8010.GoReply(1, 1, 0.2, 0.3, 0.4, 30, 0, 0))
    mit_cmd = mit.MitCommand(1.0, 2.0, 50.0, 1.0, 3.0)
    # Frames whose leg-motor block differs every time: the decoder's memo never hits (a walking robot).
    varied = [b1.encode_high_state(b1.HighState(motor_state=(b1.MotorState(q=i * 1e-3),) * 20)) for i in range(64)]
    counter = iter(range(10**9))
    return {
        "b1_encode_us": _median_us(lambda: b1.encode_high_cmd(cmd), samples),
        # Headline: every frame new, as from a walking robot; `repeated`: the memoised case (sim).
        "b1_decode_us": _median_us(lambda: b1.decode_high_state(varied[next(counter) % 64]), samples),
        "b1_decode_repeated_us": _median_us(lambda: b1.decode_high_state(state_frame), samples),
        "b1_cmd_decode_us": _median_us(lambda: b1.decode_high_cmd(cmd_frame), samples),
        "b1_state_encode_us": _median_us(lambda: b1.encode_high_state(state), samples),
        "z1_encode_us": _median_us(lambda: z1.encode_send_cmd(z1_cmd), samples),
        "z1_decode_us": _median_us(lambda: z1.decode_recv_state(z1_state_frame), samples),
        "gom8010_encode_us": _median_us(lambda: gom8010.encode_command(go_cmd), samples),
        "gom8010_decode_us": _median_us(lambda: gom8010.decode_reply(go_reply), samples),
        "mit_encode_us": _median_us(lambda: mit.encode_command(mit_cmd), samples),
    }


class _Responder:
    """Answers every HighCmd with one HighState, on its own thread (blocking receive)."""

    def __init__(self, realtime_priority: int | None = None) -> None:
        self.realtime_priority = realtime_priority
        self.transport = UdpTransport(("127.0.0.1", 0), reply_to_sender=True, frame_sizes=(b1.HIGH_CMD_SIZE,))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-responder", daemon=True)
        self.received = 0
        self.sent = 0

    def _run(self) -> None:
        if self.realtime_priority is not None:
            request_realtime(self.realtime_priority)
        x = 0.0
        while not self._stop.is_set():
            frame = self.transport.receive(0.05)
            if frame is None:
                continue
            cmd = b1.decode_high_cmd(frame)
            self.received += 1
            x += cmd.velocity[0] * 0.002
            self.transport.send(b1.encode_high_state(b1.HighState(mode=cmd.mode, position=(x, 0.0, 0.0))))
            self.sent += 1

    def start(self) -> "_Responder":
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.transport.close()


def loop_timings(duration_s: float, realtime_priority: int | None = None) -> dict[str, Any]:
    responder = _Responder(realtime_priority).start()
    period = 0.002
    record = int(duration_s / period) + 1000
    base = B1Base(UdpTransport(("127.0.0.1", 0), responder.transport.local_address), WallClock(), B1Config())
    try:
        base.start(record_periods=record, realtime_priority=realtime_priority)
        t_end = time.monotonic() + duration_s
        while time.monotonic() < t_end:
            if base.fault is None:
                base.set_velocity(0.3, 0.0, 0.0)
            time.sleep(0.02)
        loop = base.loop
        assert loop is not None
        loop.stop()
        periods_ms = loop.periods() * 1000.0
        cycles = loop.cycles
        time.sleep(0.05)  # let the last commands and replies land
        sent, received, answered = base.stats.frames_sent, responder.received, responder.sent
        base.step()  # reads every reply so far (its own command's reply is not counted)
        states = base.stats.states_received
    finally:
        base.close(stop_frames=0)
        responder.close()
    expected = int(round(duration_s / period))
    lost_commands = sent - received
    lost_states = answered - states
    return {
        "loop_duration_s": duration_s,
        "loop_target_period_ms": period * 1000.0,
        "loop_period_p50_ms": float(np.percentile(periods_ms, 50)) if len(periods_ms) else None,
        "loop_period_p99_ms": float(np.percentile(periods_ms, 99)) if len(periods_ms) else None,
        "loop_period_max_ms": float(np.max(periods_ms)) if len(periods_ms) else None,
        "loop_jitter_p99_ms": float(np.percentile(np.abs(periods_ms - period * 1000.0), 99))
        if len(periods_ms)
        else None,
        "loop_cycles": cycles,
        "loop_cycles_expected": expected,
        "loop_cycles_missed": max(expected - cycles, 0),
        "loop_overruns": loop.overruns,
        "loop_frames_lost": max(lost_commands, 0) + max(lost_states, 0),
        "loop_commands_lost": lost_commands,
        "loop_states_lost": lost_states,
        "loop_fault": None if base.fault is None else str(base.fault),
        "loop_realtime": loop.realtime,
        "loop_realtime_refused": loop.realtime_refused,
    }


def main(argv: list[str]) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="geff bench drivers")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of the 500 Hz UDP loop (default 10)")
    parser.add_argument("--samples", type=int, default=5000, help="calls per codec timing (default 5000)")
    parser.add_argument(
        "--realtime", type=int, default=80, help="SCHED_FIFO priority for the second loop run (1-99; 0: skip it)"
    )
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.samples < 1 or not 0 <= args.realtime <= 99:
        parser.error("--duration must be > 0, --samples >= 1 and --realtime in [0, 99]")
    result: dict[str, Any] = {"bench": "drivers"}
    result.update(codec_timings(args.samples))
    ordinary = loop_timings(args.duration)
    if args.realtime:
        result.update(loop_timings(args.duration, realtime_priority=args.realtime))
        result["ordinary"] = {k.removeprefix("loop_"): v for k, v in ordinary.items()}
    else:
        result.update(ordinary)
    return result
