"""`geff bench sim`: ray-cast frame time, physics step time, and the real-time factor.

    geff bench sim [--world kitchen] [--seconds 6] [--frames 12] [--repeats 3]

Headline keys: `raycast_ms_320x240`, `raycast_ms_640x480` (median ms per head-camera capture,
noise and shading included, the cast split over `ray_threads` threads), `physics_step_us` (median µs per 2 ms physics step while the base
drives), `real_time_factor` (simulated s per wall s of the full lock-step harness: drivers,
stand-ins, physics, head camera at 5 Hz, 320x240, driving the base) at the robot's 2 ms
control cycle, the median of `--repeats` runs (each listed in `real_time_factor_runs`);
`real_time_factor_10ms_control_cycle` is the same with `control_period=0.01`.
The breakdown keys say where the time goes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

CAMERA_HZ = 5.0


def _capture_ms(world: Any, width: int, height: int, frames: int, threads: int | None = None) -> tuple[float, float]:
    from drivers.camera import CameraIntrinsics
    from sim.cameras import DEFAULT_HFOV_DEG, head_camera

    cam = head_camera(world, intrinsics=CameraIntrinsics.from_hfov(width, height, DEFAULT_HFOV_DEG), threads=threads)
    cam.capture()  # warm up
    full, cast = [], []
    for _ in range(frames):
        t0 = time.perf_counter()
        cam.capture()
        full.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        cam.cast()
        cast.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(full), statistics.median(cast)


def _physics_us(world: Any, steps: int) -> float:
    world.command_base(0.3, 0.0, -0.3)
    samples = []
    for _ in range(steps):
        t0 = time.perf_counter()
        world.step(0.002)
        samples.append((time.perf_counter() - t0) * 1e6)
    world.command_base(0.0, 0.0, 0.0)
    return statistics.median(samples)


def _harness_rtf(
    world_name: str, seconds: float, camera: bool, control_period: float = 0.002
) -> tuple[float, float, int]:
    """(real-time factor by wall time, by this process's CPU time, frames captured)."""
    from sim.harness import SimHarness

    h = SimHarness(world_name, seed=0, control_period=control_period)
    try:
        h.base.walk()
        h.step(1.0)  # objects settle onto their receptacles and fall asleep, as in any run
        frames = 0
        period = 1.0 / CAMERA_HZ
        steps = int(round(seconds / period))
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            h.base.set_velocity(0.3, 0.0, -0.3)  # a 1 m circle clear of the furniture
            h.step(period)
            if camera:
                h.head_camera.capture()
                frames += 1
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        h.close()
    return steps * period / wall, steps * period / cpu, frames


def _world_rtf(world: Any, seconds: float) -> float:
    from sim.cameras import head_camera

    cam = head_camera(world)
    period = 1.0 / CAMERA_HZ
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / period))):
        world.command_base(0.3, 0.0, -0.3)
        world.step(period)
        cam.capture()
    return seconds / (time.perf_counter() - t0)


def main(argv: list[str]) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="geff bench sim", description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="kitchen")
    parser.add_argument("--seconds", type=float, default=6.0, help="simulated seconds per real-time-factor run")
    parser.add_argument("--frames", type=int, default=12, help="frames per ray-cast median")
    parser.add_argument("--steps", type=int, default=2000, help="physics steps for the step median")
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="real-time-factor runs per setting; the median is reported (this VM's speed drifts)",
    )
    args = parser.parse_args(argv)

    from sim.cameras import default_ray_threads
    from sim.catalog import load_world
    from sim.world import SimWorld

    spec = load_world(args.world)
    world = SimWorld(spec)
    world.step(0.5)  # objects settle and fall asleep
    full_320, cast_320 = _capture_ms(world, 320, 240, args.frames)
    _, cast_320_one = _capture_ms(world, 320, 240, args.frames, threads=1)
    full_640, cast_640 = _capture_ms(world, 640, 480, max(3, args.frames // 3))
    physics = _physics_us(world, args.steps)
    world.reset()
    world_rtf = _world_rtf(world, args.seconds)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    runs: dict[str, list[tuple[float, float, int]]] = {"camera": [], "no_camera": [], "camera_10ms": []}
    for _ in range(args.repeats):  # interleaved, so a slow spell of the machine hits all three alike
        runs["camera"].append(_harness_rtf(args.world, args.seconds, camera=True))
        runs["no_camera"].append(_harness_rtf(args.world, args.seconds, camera=False))
        runs["camera_10ms"].append(_harness_rtf(args.world, args.seconds, camera=True, control_period=0.01))

    def median(key: str, i: int) -> float:
        return float(statistics.median(r[i] for r in runs[key]))

    rtf, rtf_cpu, frames = median("camera", 0), median("camera", 1), runs["camera"][0][2]
    rtf_no_camera = median("no_camera", 0)
    rtf_10ms, rtf_10ms_cpu = median("camera_10ms", 0), median("camera_10ms", 1)
    # Wall time per simulated second, split: what the cameras add, what physics costs, the rest
    # (drivers, codecs, stand-ins, the harness loop).
    per_s_total = 1.0 / rtf
    per_s_no_camera = 1.0 / rtf_no_camera
    physics_per_s = physics * 1e-6 * 500
    return {
        "world": args.world,
        "raycast_ms_320x240": round(full_320, 2),
        "raycast_ms_640x480": round(full_640, 2),
        "physics_step_us": round(physics, 1),
        "real_time_factor": round(rtf, 2),
        "real_time_factor_target": 5.0,
        "real_time_factor_runs": [round(r[0], 2) for r in runs["camera"]],
        "cast_only_ms_320x240": round(cast_320, 2),
        "cast_only_ms_320x240_one_thread": round(cast_320_one, 2),
        "ray_threads": default_ray_threads(),
        "cast_only_ms_640x480": round(cast_640, 2),
        "real_time_factor_without_camera": round(rtf_no_camera, 2),
        "real_time_factor_10ms_control_cycle": round(rtf_10ms, 2),
        # Simulated s per s of this process's CPU: what the machine would give if not shared.
        "real_time_factor_by_cpu_time": round(rtf_cpu, 2),
        "real_time_factor_10ms_control_cycle_by_cpu_time": round(rtf_10ms_cpu, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "real_time_factor_physics_and_camera_only": round(world_rtf, 2),
        "wall_ms_per_sim_s": {
            "camera_5hz": round((per_s_total - per_s_no_camera) * 1e3, 1),
            "physics": round(physics_per_s * 1e3, 1),
            "drivers_standins_harness": round(max(per_s_no_camera - physics_per_s, 0.0) * 1e3, 1),
        },
        "frames": frames,
        "sim_seconds": args.seconds,
        "geoms": int(world.model.ngeom),
        "repeats": args.repeats,
        "note": "medians (real-time factors over --repeats interleaved runs); lock-step cycle 2 ms; wall-clock keys depend on free cores (see load_average_1min)",
    }
