"""Simulated RGB-D cameras by MuJoCo ray casting (`mj_multiRay`; no OpenGL needed).

One ray per pixel from the optical centre. Depth is the z coordinate in the optical frame
(z forward, x right, y down), metres, 0 where invalid. Segmentation ids are one per
(instance, part) of the model, with `(object_label, part_label)` in the label table. Colour is the
hit geom's colour shaded by a fixed sun and a headlight (Lambert), so surfaces facing away are
darker. Noise is seeded: depth noise grows with the square of the distance like a structured-light
sensor, a fraction of pixels drop out, and returns outside the working range are invalid.

A frame is rendered in four fixed bands of pixels, taken in turn by threads: MuJoCo's Python
binding releases the GIL inside `mj_multiRay`, numpy does in its loops, and every ray is
independent. Each band draws its noise from its own stream, keyed by (seed, camera, frame,
band), so a frame is the same bit for bit on any number of threads. `mj_multiRay` allocates on
its `MjData`'s stack, so each extra thread casts on its own `MjData`, a copy (`mj_copyData`)
taken just before the cast. Rays that cannot meet anything movable are cast against the
world's static scene instead of the full model (`sim.ray_culling`): same image, fewer bodies
tested per ray.
"""

from __future__ import annotations

import itertools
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
from sim.ray_culling import tile_cones, tiles_meeting_spheres
from sim.world import SimWorld

DEFAULT_HFOV_DEG = 87.0  # like a structured-light RGB-D head camera
_SUN = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])
_SKY = np.array([0.72, 0.8, 0.92])
_UP = np.array([0.0, 0.0, 1.0])  # the ground's normal
# Shade = ambient + sun weight * |n . sun| + head weight * |n . ray|, on the geom's colour.
_AMBIENT, _SUN_WEIGHT, _HEAD_WEIGHT = 0.35, 0.4, 0.25
_SUN_WEIGHTED = _SUN_WEIGHT * _SUN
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
        self._lanes = min(self.threads, _BLOCKS)  # more threads than bands would idle
        self._shadows = [mujoco.MjData(world.model) for _ in range(self._lanes - 1)]
        # Rays that cannot meet anything movable are cast against the static scene (see
        # sim.ray_culling); its poses never change, so each thread keeps its own data for good.
        self._static = world.static_scene()
        self._static_datas = [mujoco.MjData(self._static.model) for _ in range(self._lanes)]
        for sd in self._static_datas:
            mujoco.mj_kinematics(self._static.model, sd)
        self._static_to_full = np.append(self._static.full_geom, -1).astype(np.int32)  # index -1 -> -1
        moving = np.ones(world.model.ngeom, dtype=bool)
        moving[self._static.full_geom] = False
        moving &= world.model.geom_bodyid != exclude_body
        self._moving_geoms = np.flatnonzero(moving)
        # Noise streams are keyed by camera name, so adding a camera does not change another's noise.
        self._seed = int(seed)
        self._name_key = sum(ord(c) for c in name)
        self._count = 0
        self._cutoff = self.noise.max_range * 2.0
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
        rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
        norm = np.linalg.norm(rays, axis=1)
        self._unit_rays_cam = rays / norm[:, None]
        self._cos = 1.0 / norm  # depth = distance along the ray * cos(angle to the optical axis)
        self._cones = tile_cones(self._unit_rays_cam, k.width, k.height)
        self._block_bounds = np.linspace(0, k.width * k.height, _BLOCKS + 1).astype(int)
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
        return self._render(T, None).ray_image(self.intrinsics)

    def capture(self) -> RGBDFrame:
        """A posed, noisy RGB-D frame with ground-truth segmentation, stamped on the clock."""
        T = self.T_world_cam()
        self._count += 1
        r = self._render(T, self._count)
        k = self.intrinsics
        stamp = self.clock.now() if self.clock is not None else self.world.time
        return RGBDFrame(
            rgb=r.rgb.reshape(k.height, k.width, 3),
            depth=r.noisy_depth.reshape(k.height, k.width),
            intrinsics=k,
            T_world_cam=T,
            stamp=float(stamp),
            frame_id=f"{self.name}-{self._count:06d}",
            camera=self.name,
            segmentation=Segmentation(
                ids=r.ids.reshape(k.height, k.width), labels=dict(self.world.built.segment_labels)
            ),
        )

    # -- rendering ---------------------------------------------------------------------------
    def _render(self, T: NDArray[np.float64], frame: int | None) -> "_Buffers":
        """Cast (and, for frame number `frame`, shade and add noise to) every block of the image.

        Up to `self.threads` lanes (lane 0 on this thread) take the next block until none is
        left, so a lane that starts late (a waking thread) leaves its share to the others; a
        block's result does not depend on which lane renders it, so neither does the frame.
        """
        m, d = self.world.model, self.world.data
        origin = np.ascontiguousarray(T[:3, 3])
        g = self._moving_geoms
        tiles = tiles_meeting_spheres(self._cones, T[:3, :3], origin, d.geom_xpos[g], m.geom_rbound[g], self._cutoff)
        near = np.flatnonzero(tiles[self._cones.pixel_tile])
        splits = np.searchsorted(near, self._block_bounds)
        buf = _Buffers.empty(len(self._cos), shaded=frame is not None)
        lanes = self._lanes
        blocks = itertools.count()  # next() is atomic under the GIL: each block is taken once

        def lane(i: int, full_data: mujoco.MjData) -> None:
            while (j := next(blocks)) < _BLOCKS:
                self._render_block(
                    j, T, origin, near[splits[j] : splits[j + 1]], full_data, self._static_datas[i], buf, frame
                )

        if lanes == 1:
            lane(0, d)
            return buf
        if len(near):
            for shadow in self._shadows:
                mujoco.mj_copyData(shadow, m, d)  # ~15 us; the full cast reads body and geom poses
        pool = _ray_pool()
        futures = [pool.submit(lane, i + 1, shadow) for i, shadow in enumerate(self._shadows)]
        lane(0, d)
        for future in futures:
            future.result()
        return buf

    def _render_block(
        self,
        j: int,
        T: NDArray[np.float64],
        origin: NDArray[np.float64],
        near: NDArray[np.intp],
        full_data: mujoco.MjData,
        static_data: mujoco.MjData,
        buf: "_Buffers",
        frame: int | None,
    ) -> None:
        """Block j (pixels a..b): every ray against the static scene and the ground, then the
        `near` ones (those of tiles that may meet a movable geom, a few) again against the full
        model, overwriting that answer; then depth, and for a frame colour, noise and segment ids."""
        a, b = int(self._block_bounds[j]), int(self._block_bounds[j + 1])
        dirs = _rotate(self._unit_rays_cam[a:b], T[:3, :3], buf.dirs[a:b])
        geom, dist, normal = buf.geom[a:b], buf.dist[a:b], buf.normal[a:b]
        mujoco.mj_multiRay(
            self._static.model,
            static_data,
            origin,
            dirs.reshape(-1),
            self._static.ray_groups,
            1,
            -1,
            geom,
            dist,
            normal.reshape(-1),
            b - a,
            self._cutoff,
        )
        geom[:] = self._static_to_full[geom]  # static ids -> full-model ids (-1 stays -1)
        t, ground = self._static.ground.hit(origin, dirs)
        below = t < np.where(geom < 0, np.inf, dist)  # the ground is nearer, or the only hit
        np.copyto(geom, ground, where=below)
        np.copyto(dist, t, where=below)
        np.copyto(normal, _UP, where=below[:, None])
        if len(near):
            n = len(near)
            hit, dd, nn = np.empty(n, dtype=np.int32), np.empty(n), np.empty((n, 3))
            mujoco.mj_multiRay(
                self.world.model,
                full_data,
                origin,
                buf.dirs[near].reshape(-1),
                None,
                1,
                self.exclude_body,
                hit,
                dd,
                nn.reshape(-1),
                n,
                self._cutoff,
            )
            buf.geom[near], buf.dist[near], buf.normal[near] = hit, dd, nn
        # A miss has dist -1; depth is distance along the ray times its cosine to the axis.
        depth = np.multiply(dist, self._cos[a:b], out=buf.depth[a:b])
        missed = geom < 0
        depth[missed] = 0.0
        if frame is None:
            return
        # Each block draws from its own stream, keyed by (camera, frame, block): the noise is
        # the same whichever thread renders the block, and however many there are.
        rng = np.random.default_rng([self._seed, self._name_key, frame, j])
        self._noisy_depth(depth, rng, out=buf.noisy_depth[a:b])
        self._shade(geom, normal, dirs, missed, rng, out=buf.rgb[a:b])
        np.take(self._segment, geom, out=buf.ids[a:b], mode="wrap")  # index -1 -> the last entry, -1

    # In place into the frame's buffers: fewer temporaries of band size (19,200 pixels at 320x240).
    def _shade(
        self,
        geom: NDArray[np.int32],
        normal: NDArray[np.float64],
        dirs: NDArray[np.float64],
        missed: NDArray[np.bool_],
        rng: np.random.Generator,
        out: NDArray[np.uint8],
    ) -> None:
        """Lambert shading of each pixel's geom colour by the sun and a headlight, plus noise."""
        rgb = np.take(self._colour_table, geom, axis=0, mode="wrap")  # geom -1 (no hit) takes the sky row
        shade = normal @ _SUN_WEIGHTED  # a matrix-vector product: a quarter of einsum's time here
        np.abs(shade, out=shade)
        head = np.einsum("nc,nc->n", normal, dirs)
        np.abs(head, out=head)
        head *= _HEAD_WEIGHT
        shade += head
        shade += _AMBIENT
        shade[missed] = 1.0
        rgb *= shade.astype(np.float32)[:, None]
        if self.noise.rgb_sigma > 0:
            # Sensor noise on brightness, 0..255 units (one draw per pixel, not per channel: a third of the cost).
            noise = rng.standard_normal(len(shade), dtype=np.float32)
            noise *= np.float32(self.noise.rgb_sigma)
            rgb += noise[:, None]
        np.clip(rgb, 0, 255, out=rgb)
        np.copyto(out, rgb, casting="unsafe")

    def _noisy_depth(self, depth: NDArray[np.float32], rng: np.random.Generator, out: NDArray[np.float32]) -> None:
        """Depth with noise growing with its square, dropouts, and the range limits (0 invalid)."""
        nz = self.noise
        if nz.sigma_at_1m > 0:
            rng.standard_normal(len(depth), dtype=np.float32, out=out)
            out *= np.float32(nz.sigma_at_1m)
            out *= depth
            out *= depth
            out += depth
        else:
            out[:] = depth
        valid = depth > 0
        valid &= out >= nz.min_range
        valid &= out <= nz.max_range
        if nz.dropout > 0:
            valid &= rng.random(len(depth), dtype=np.float32) >= nz.dropout
        np.copyto(out, np.float32(0.0), where=~valid)


_BLOCKS = 4  # a frame is rendered in this many bands of pixels, whatever the thread count
_BLAS_ROWS = 16384  # OpenBLAS multithreads products of more rows than about 32k, burning a core for nothing


def _rotate(v: NDArray[np.float64], R: NDArray[np.float64], out: NDArray[np.float64]) -> NDArray[np.float64]:
    """out = v @ R.T for an (n, 3) array, in chunks small enough to stay on this thread."""
    for i in range(0, len(v), _BLAS_ROWS):
        np.dot(v[i : i + _BLAS_ROWS], R.T, out=out[i : i + _BLAS_ROWS])
    return out


@dataclass
class _Buffers:
    """One render's per-pixel arrays (flat, row-major); each block writes its own slice."""

    dirs: NDArray[np.float64]  # (n, 3) unit ray directions, world frame
    geom: NDArray[np.int32]
    dist: NDArray[np.float64]
    normal: NDArray[np.float64]  # (n, 3)
    depth: NDArray[np.float32]
    noisy_depth: NDArray[np.float32]
    rgb: NDArray[np.uint8]  # (n, 3)
    ids: NDArray[np.int32]

    @classmethod
    def empty(cls, n: int, shaded: bool) -> "_Buffers":
        k = n if shaded else 0
        return cls(
            np.empty((n, 3)),
            np.empty(n, dtype=np.int32),
            np.empty(n),
            np.empty((n, 3)),
            np.empty(n, dtype=np.float32),
            np.empty(k, dtype=np.float32),
            np.empty((k, 3), dtype=np.uint8),
            np.empty(k, dtype=np.int32),
        )

    def ray_image(self, k: CameraIntrinsics) -> RayImage:
        h, w = k.height, k.width
        return RayImage(
            self.depth.reshape(h, w), self.geom.reshape(h, w), self.normal.reshape(h, w, 3), self.dirs.reshape(h, w, 3)
        )


def head_camera(
    world: SimWorld,
    intrinsics: CameraIntrinsics | None = None,
    noise: DepthNoise | None = None,
    seed: int = 0,
    clock: Clock | None = None,
    threads: int | None = None,
) -> RayCastCamera:
    """The head RGB-D camera at the front of the B1 body (default 320x240, 87 deg HFOV)."""
    b = world.built
    return RayCastCamera(
        world,
        "head",
        b.head_camera_body,
        b.T_body_head,
        intrinsics,
        noise,
        seed,
        clock,
        exclude_body=b.base_body,
        threads=threads,
    )


def wrist_camera(
    world: SimWorld,
    intrinsics: CameraIntrinsics | None = None,
    noise: DepthNoise | None = None,
    seed: int = 0,
    clock: Clock | None = None,
    threads: int | None = None,
) -> RayCastCamera:
    """The in-wrist RGB-D camera on the Z1's last link, looking along the jaws (close range)."""
    b = world.built
    noise = noise if noise is not None else DepthNoise(sigma_at_1m=0.001, min_range=0.07, max_range=2.0)
    k = intrinsics or CameraIntrinsics.from_hfov(320, 240, 87.0)
    return RayCastCamera(
        world,
        "wrist",
        b.last_link_body,
        b.T_body_wrist,
        k,
        noise,
        seed,
        clock,
        exclude_body=b.last_link_body,
        threads=threads,
    )


def hfov_deg(k: CameraIntrinsics) -> float:
    """Horizontal field of view of intrinsics, degrees."""
    return math.degrees(2 * math.atan(k.width / 2 / k.fx))
