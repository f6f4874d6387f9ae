"""`geff bench perception`: integrate, query, locate and frame-to-answer latency, memory, Zenoh.

Frames come from the analytic kitchen (`perception.synthetic`, perception may not import
`sim/`): a scan path of head frames at 320x240 and 640x480, repeated with varied poses for the
memory figure. Every time is a median over repetitions, in ms unless the key says s.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import socket
import statistics
import time
from typing import Callable

import numpy as np

from drivers.camera import CameraIntrinsics, RGBDFrame
from perception.synthetic import SyntheticScene, kitchen_scene, look_at


def _median_ms(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def scan_poses(n: int, seed: int = 0) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """`n` (eye, target) pairs wandering the analytic kitchen at head height, deterministic."""
    rng = np.random.default_rng(seed)
    targets = [(5.7, 2.5, 0.9), (2.5, 2.5, 0.7), (3.8, 1.2, 0.9), (1.0, 4.2, 0.0), (5.6, 2.3, 0.95), (0.2, 2.5, 1.2)]
    out = []
    for i in range(n):
        eye = (1.0 + 3.5 * rng.random(), 0.8 + 3.4 * rng.random(), 1.0 + 0.1 * rng.random())
        t = targets[i % len(targets)]
        if np.hypot(t[0] - eye[0], t[1] - eye[1]) < 0.6:
            eye = (eye[0] - 0.8, eye[1], eye[2])
        out.append((eye, t))
    return out


def frames(scene: SyntheticScene, K: CameraIntrinsics, n: int, prefix: str, seed: int = 0) -> list[RGBDFrame]:
    return [
        scene.render(look_at(eye, target), K, f"{prefix}{i}", stamp=0.2 * i)
        for i, (eye, target) in enumerate(scan_poses(n, seed))
    ]


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="geff bench perception")
    p.add_argument(
        "--frames",
        type=int,
        default=30,
        help="frames per integrate measurement and in the query map (default 30, at least 2)",
    )
    p.add_argument("--memory-frames", type=int, default=1000, help="frames for the memory figure (default 1000)")
    p.add_argument("--repeat", type=int, default=15, help="repetitions of each query (default 15)")
    p.add_argument("--no-zenoh", action="store_true", help="skip the Zenoh round trip")
    args = p.parse_args(argv)
    if args.frames < 2 or args.repeat < 1 or args.memory_frames < 1:
        p.error("--frames must be >= 2, --repeat and --memory-frames >= 1")

    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from perception.service import make_perception

    scene = kitchen_scene()
    result: dict = {
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, {platform.python_implementation()} {platform.python_version()}"
    }
    t0 = time.perf_counter()
    svc = make_perception({})
    result["startup_s"] = round(time.perf_counter() - t0, 2)

    for w, h in [(320, 240), (640, 480)]:
        K = CameraIntrinsics.from_hfov(w, h, 87.0)
        batch = frames(scene, K, args.frames, f"i{w}-")
        svc.reset()
        warm = batch[: min(len(batch) - 1, max(1, len(batch) // 3))]
        for f in warm:
            svc.integrate(f)
        times = []
        for f in batch[len(warm) :]:
            t = time.perf_counter()
            svc.integrate(f)
            times.append(time.perf_counter() - t)
        result[f"integrate_ms_{w}x{h}"] = round(1000 * statistics.median(times), 2)

    # Queries on a 320x240 map of the whole kitchen.
    K = CameraIntrinsics.from_hfov(320, 240, 87.0)
    svc.reset()
    scan = frames(scene, K, args.frames, "q")
    for f in scan:
        svc.integrate(f)
    result["map_points"] = len(svc.point_map())
    svc.locate("cup")  # embeddings cached, as in steady state
    # query_ms / locate_ms score the whole map (the relevance cache emptied first, as a map
    # nothing was asked of yet); *_unchanged: asked again, nothing changed.
    cold = svc._relevance_cache.clear
    result["query_ms"] = round(_median_ms(lambda: (cold(), svc.query(["mug"])), args.repeat), 2)
    result["locate_ms"] = round(_median_ms(lambda: (cold(), svc.locate("cup")), args.repeat), 2)
    result["query_ms_unchanged"] = round(_median_ms(lambda: svc.query(["mug"]), args.repeat), 2)
    result["locate_ms_unchanged"] = round(_median_ms(lambda: svc.locate("cup"), args.repeat), 2)
    mug = svc.locate("mug")
    if mug:
        result["query_part_ms"] = round(_median_ms(lambda: svc.query_part(mug[0], "handle"), args.repeat), 2)
    # After one new frame each (what a mission sees): only the rows the frame changed are
    # scored again (perception.scoring.RelevanceCache); the figures above are a map unchanged
    # since the same texts were last asked.
    query_after, locate_after = [], []
    for i, f in enumerate(frames(scene, K, 2 * args.repeat, "r", seed=5)):
        svc.integrate(f)
        t = time.perf_counter()
        svc.query(["mug"]) if i % 2 == 0 else svc.locate("cup")
        (query_after if i % 2 == 0 else locate_after).append(time.perf_counter() - t)
    result["query_ms_after_frame"] = round(1000 * statistics.median(query_after), 2)
    result["locate_ms_after_frame"] = round(1000 * statistics.median(locate_after), 2)
    svc.grid()
    result["grid_ms_cached"] = round(_median_ms(lambda: svc.grid(), args.repeat), 2)
    extra = frames(scene, K, args.repeat, "g", seed=7)
    grid_times, answer_times = [], []
    for f in extra:
        t = time.perf_counter()
        svc.integrate(f)
        svc.locate("cup")
        answer_times.append(time.perf_counter() - t)
    for f in frames(scene, K, args.repeat, "h", seed=8):
        svc.integrate(f)
        t = time.perf_counter()
        svc.grid()
        grid_times.append(time.perf_counter() - t)
    result["grid_ms_after_frame"] = round(1000 * statistics.median(grid_times), 2)
    # Paper: GeFF 0.39 s on an AGX Orin; ConceptGraph-Online 4.63 s.
    result["frame_to_answer_s"] = round(statistics.median(answer_times), 4)
    result["distance_ms_1000_points"] = round(
        _median_ms(lambda: svc.distance(np.random.default_rng(0).random((1000, 3)) * [6, 5, 2]), args.repeat), 2
    )

    if not args.no_zenoh:
        result.update(_zenoh(svc, scan, args.repeat))

    svc.reset()
    rss0 = _rss_mb()
    t = time.perf_counter()
    for i, (eye, target) in enumerate(scan_poses(args.memory_frames, seed=3)):
        svc.integrate(scene.render(look_at(eye, target), K, f"m{i}", stamp=0.2 * i))
    result["memory_frames"] = args.memory_frames
    result["memory_mb_1000_frames"] = round(svc.stats()["memory_bytes"] / 1e6, 1)
    result["memory_points"] = len(svc.point_map())
    result["memory_run_s"] = round(time.perf_counter() - t, 1)
    result["peak_rss_mb"] = round(max(_rss_mb(), rss0), 1)
    return result


def _zenoh(local, scan: list[RGBDFrame], repeat: int) -> dict:  # type: ignore[no-untyped-def]
    from perception.remote import PerceptionServer, RemotePerception
    from perception.service import make_perception

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    s.close()
    with PerceptionServer(lambda: make_perception({}), listen=endpoint) as server:
        remote = RemotePerception(endpoint, robot="bench", timeout=60)
        remote.ping()
        integrate_remote = []
        for f in scan:
            t = time.perf_counter()
            remote.integrate(f)
            integrate_remote.append(time.perf_counter() - t)
        served = server.service("bench")
        locate_remote = _median_ms(lambda: remote.locate("cup"), repeat)
        locate_local = _median_ms(lambda: served.locate("cup"), repeat)
        ping = _median_ms(remote.ping, repeat)
        remote.close()
    return {
        "zenoh_ping_ms": round(ping, 3),
        "zenoh_locate_ms": round(locate_remote, 2),
        "zenoh_overhead_ms": round(locate_remote - locate_local, 2),
        "zenoh_integrate_ms_320x240": round(1000 * statistics.median(integrate_remote), 2),
    }
