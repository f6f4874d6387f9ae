"""Simulated RGB-D cameras by MuJoCo ray casting (`mj_multiRay`; no OpenGL needed).

One ray per pixel from the optical centre. Depth is the z coordinate in the optical frame
(z forward, x right, y down), metres, 0 where invalid. Segmentation ids are one per
(instance, part) of the model, with `(object_label, part_label)` in the label table. Colour is the
hit geom's colour shaded by a fixed sun and a headlight (Lambert), so surfaces facing away are
darker. Noise is seeded: depth noise grows with the square of the distance like a structured-light
sensor, a fraction of pixels drop out, and returns outside the working range are invalid.

The cast is split across threads: MuJoCo's Python binding releases the GIL inside
`mj_multiRay`, and every ray is independent, so a frame takes about 1/k of the time on k free
cores with the same result bit for bit. `mj_multiRay` allocates on its `MjData`'s stack, so each
extra thread casts on its own `MjData`, a copy (`mj_copyData`) taken just before the cast.
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation
from drivers.clock import Clock
from sim.world import SimWorld

DEFAULT_HFOV_DEG = 87.0  # like a structured-light RGB-D head camera
_SUN = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])
_SKY = np.array([0.72, 0.8, 0.92])
_MAX_RAY_THREADS = 4  # beyond this a 320x240 frame is too small to split usefully


def default_ray_threads() -> int:
    """Threads a cast uses unless told: the cores this process may run on, at most 4."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, _MAX_RAY_THREADS))


_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _ray_pool() -> ThreadPoolExecutor:
    """One process-wide pool for every camera's casts (cameras have no close(); threads would leak)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=_MAX_RAY_THREADS - 1, thread_name_prefix="raycast")
        return _POOL


@dataclass(frozen=True)
class DepthNoise:
    """Sensor model. `sigma_at_1m` m of depth noise at 1 m (scales with depth^2); `dropout` is
    the fraction of pixels with no return; `min_range`/`max_range` m; `rgb_sigma` in 0..255 units."""

    sigma_at_1m: float = 0.0015
    dropout: float = 0.005
    min_range: float = 0.15
    max_range: float = 8.0
    rgb_sigma: float = 2.0

    @classmethod
    def none(cls, max_range: float = 50.0) -> "DepthNoise":
        """A perfect sensor (ground-truth renders)."""
        return cls(0.0, 0.0, 0.0, max_range, 0.0)


@dataclass(frozen=True)
class RayImage:
    """The noise-free result of one cast: depth (m), geom ids (-1 none), unit normals (world)."""

    depth: NDArray[np.float32]
    geom: NDArray[np.int32]
    normal: NDArray[np.float64]
    dirs_world: NDArray[np.float64]


class RayCastCamera:
    """A camera fixed to a body of the world's model (`T_body_cam` in the body frame).

    `capture()` renders the world as it is now: in lock-step nothing moves while it casts.
    """

    def __init__(
        self,
        world: SimWorld,
        name: str,
        body: int,
        T_body_cam: NDArray[np.float64],
        intrinsics: CameraIntrinsics | None = None,
        noise: DepthNoise | None = None,
        seed: int = 0,
        clock: Clock | None = None,
        exclude_body: int = -1,
        threads: int | None = None,
    ) -> None:
        self.world = world
        self.name = name
        self.body = body
        self.T_body_cam = np.asarray(T_body_cam, dtype=np.float64)
        self.intrinsics = intrinsics or CameraIntrinsics.from_hfov(320, 240, DEFAULT_HFOV_DEG)
        self.noise = noise if noise is not None else DepthNoise()
        self.clock = clock
        self.exclude_body = exclude_body
        self.threads = default_ray_threads() if threads is None else int(threads)
        if self.threads < 1:
            raise ValueError(f"RayCastCamera {name!r}: threads must be >= 1, got {threads}")
        self._shadows = [mujoco.MjData(world.model) for _ in range(self.threads - 1)]
        # One stream per camera name, so adding a camera does not change another's noise.
        self._rng = np.random.default_rng([seed, sum(ord(c) for c in name)])
        self._count = 0
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
        rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
        norm = np.linalg.norm(rays, axis=1)
        self._unit_rays_cam = rays / norm[:, None]
        self._cos = (1.0 / norm)  # depth = distance along the ray * cos(angle to the optical axis)
        m = world.model
        # Colour per geom (0..255), plus a last row for rays that hit nothing (index -1).
        self._colour_table = (np.vstack([m.geom_rgba[:, :3], _SKY]) * 255.0).astype(np.float32)
        self._segment = np.append(world.built.geom_segment, -1).astype(np.int32)  # index -1 -> -1

    def T_world_cam(self) -> NDArray[np.float64]:
        """The optical frame's pose in the world now."""
        return self.world.body_pose(self.body) @ self.T_body_cam

    def cast(self, T_world_cam: NDArray[np.float64] | None = None) -> RayImage:
        """Cast every pixel's ray (noise-free)."""
        T = self.T_world_cam() if T_world_cam is None else T_world_cam
        # einsum, not `@`: a threaded BLAS spends ~25 ms of CPU on this skinny product.
        dirs = np.einsum("nj,kj->nk", self._unit_rays_cam, T[:3, :3])
        k = self.intrinsics
        n = k.width * k.height
        geom = np.empty(n, dtype=np.int32)  # fresh buffers: the result owns them, no copies
        dist = np.empty(n, dtype=np.float64)
        normal = np.empty(3 * n, dtype=np.float64)
        self._multi_ray(np.ascontiguousarray(T[:3, 3]), dirs.reshape(-1), geom, dist, normal)
        # A miss has dist -1; depth is distance along the ray times its cosine to the axis.
        depth = np.multiply(dist, self._cos, dtype=np.float32)
        depth[geom < 0] = 0.0
        shape = (k.height, k.width)
        return RayImage(depth.reshape(shape), geom.reshape(shape), normal.reshape(k.height, k.width, 3),
                        dirs.reshape(k.height, k.width, 3))

    def _multi_ray(self, origin: NDArray[np.float64], dirs: NDArray[np.float64], geom: NDArray[np.int32],
                   dist: NDArray[np.float64], normal: NDArray[np.float64]) -> None:
        """`mj_multiRay` over all rays, in `self.threads` contiguous slices (results written in place)."""
        m, d = self.world.model, self.world.data
        n, cutoff = len(geom), self.noise.max_range * 2.0

        def cast_slice(data: mujoco.MjData, a: int, b: int) -> None:
            mujoco.mj_multiRay(m, data, origin, dirs[3 * a:3 * b], None, 1, self.exclude_body,
                               geom[a:b], dist[a:b], normal[3 * a:3 * b], b - a, cutoff)

        if not self._shadows:
            cast_slice(d, 0, n)
            return
        for shadow in self._shadows:
            mujoco.mj_copyData(shadow, m, d)  # ~15 us; the cast reads body and geom poses
        bounds = np.linspace(0, n, self.threads + 1).astype(int)
        pool = _ray_pool()
        futures = [pool.submit(cast_slice, shadow, int(bounds[i + 1]), int(bounds[i + 2]))
                   for i, shadow in enumerate(self._shadows)]
        cast_slice(d, 0, int(bounds[1]))  # this thread takes the first slice
        for future in futures:
            future.result()

    def _shade(self, img: RayImage) -> NDArray[np.uint8]:
        hit = img.geom >= 0
        base = self._colour_table[img.geom]  # geom -1 (no hit) indexes the sky row
        sun = np.abs(img.normal @ _SUN)  # a matrix-vector product: a quarter of einsum's time here
        head = np.abs(np.einsum("hwc,hwc->hw", img.normal, img.dirs_world))
        shade = (0.35 + 0.4 * sun + 0.25 * head).astype(np.float32)
        shade[~hit] = 1.0
        rgb = base * shade[..., None]
        if self.noise.rgb_sigma > 0:
            # Sensor noise on brightness (one draw per pixel, not per channel: a third of the cost).
            rgb += (self._rng.standard_normal(shade.shape, dtype=np.float32) * np.float32(self.noise.rgb_sigma))[..., None]
        return np.clip(rgb, 0, 255, out=rgb).astype(np.uint8)

    def _noisy_depth(self, depth: NDArray[np.float32]) -> NDArray[np.float32]:
        nz = self.noise
        out = depth
        if nz.sigma_at_1m > 0:
            noise = self._rng.standard_normal(depth.shape, dtype=np.float32)
            out = depth + noise * np.float32(nz.sigma_at_1m) * depth * depth
        valid = (depth > 0) & (out >= nz.min_range) & (out <= nz.max_range)
        if nz.dropout > 0:
            valid &= self._rng.random(depth.shape, dtype=np.float32) >= nz.dropout
        return np.where(valid, out, np.float32(0.0)).astype(np.float32, copy=False)

    def capture(self) -> RGBDFrame:
        """A posed, noisy RGB-D frame with ground-truth segmentation, stamped on the clock."""
        T = self.T_world_cam()
        img = self.cast(T)
        rgb = self._shade(img)
        depth = self._noisy_depth(img.depth)
        ids = self._segment[img.geom]
        stamp = self.clock.now() if self.clock is not None else self.world.time
        self._count += 1
        return RGBDFrame(
            rgb=rgb, depth=depth, intrinsics=self.intrinsics, T_world_cam=T, stamp=float(stamp),
            frame_id=f"{self.name}-{self._count:06d}", camera=self.name,
            segmentation=Segmentation(ids=ids, labels=dict(self.world.built.segment_labels)),
        )


def head_camera(world: SimWorld, intrinsics: CameraIntrinsics | None = None, noise: DepthNoise | None = None,
                seed: int = 0, clock: Clock | None = None, threads: int | None = None) -> RayCastCamera:
    """The head RGB-D camera at the front of the B1 body (default 320x240, 87 deg HFOV)."""
    b = world.built
    return RayCastCamera(world, "head", b.head_camera_body, b.T_body_head, intrinsics, noise, seed, clock,
                         exclude_body=b.base_body, threads=threads)


def wrist_camera(world: SimWorld, intrinsics: CameraIntrinsics | None = None, noise: DepthNoise | None = None,
                 seed: int = 0, clock: Clock | None = None) -> RayCastCamera:
    """The in-wrist RGB-D camera on the Z1's last link, looking along the jaws (close range)."""
    b = world.built
    noise = noise if noise is not None else DepthNoise(sigma_at_1m=0.001, min_range=0.07, max_range=2.0)
    k = intrinsics or CameraIntrinsics.from_hfov(320, 240, 87.0)
    return RayCastCamera(world, "wrist", b.last_link_body, b.T_body_wrist, k, noise, seed, clock,
                         exclude_body=b.last_link_body)


def hfov_deg(k: CameraIntrinsics) -> float:
    """Horizontal field of view of intrinsics, degrees."""
    return math.degrees(2 * math.atan(k.width / 2 / k.fx))
