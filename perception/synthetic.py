"""A small analytic scene (boxes and vertical cylinders) ray-cast into posed RGB-D frames.

For perception's own tests and benchmark, which may not import `sim/` (layering): it produces
the same `RGBDFrame` + `Segmentation` the simulated cameras do, from closed-form ray/box and
ray/cylinder intersections, so ground truth (every primitive's centre) is exact.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation


@dataclass(frozen=True)
class Box:
    """Axis-aligned box: centre and full size (m)."""

    object_label: str
    part_label: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    color: tuple[int, int, int] = (180, 180, 180)


@dataclass(frozen=True)
class Cylinder:
    """Vertical cylinder: centre of its axis and radius, height (m)."""

    object_label: str
    part_label: str
    center: tuple[float, float, float]
    radius: float
    height: float
    color: tuple[int, int, int] = (200, 200, 200)


Primitive = Box | Cylinder


def _ray_box(o: NDArray, d: NDArray, box: Box) -> NDArray:
    c, h = np.asarray(box.center), np.asarray(box.size) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (c - h - o) * inv
        t2 = (c + h - o) * inv
    t1 = np.nan_to_num(t1, nan=-np.inf)
    t2 = np.nan_to_num(t2, nan=np.inf)
    tmin = np.minimum(t1, t2).max(axis=1)
    tmax = np.maximum(t1, t2).min(axis=1)
    hit = tmax >= np.maximum(tmin, 1e-6)
    t = np.where(tmin > 1e-6, tmin, tmax)
    return np.where(hit, t, np.inf)


def _ray_cylinder(o: NDArray, d: NDArray, cyl: Cylinder) -> NDArray:
    cx, cy, cz = cyl.center
    ox, oy = o[0] - cx, o[1] - cy
    dx, dy = d[:, 0], d[:, 1]
    a = dx * dx + dy * dy
    b = 2 * (ox * dx + oy * dy)
    c = ox * ox + oy * oy - cyl.radius**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.maximum(disc, 0))
        t_side = (-b - sq) / (2 * a)
    z_side = o[2] + t_side * d[:, 2]
    side_ok = (disc >= 0) & (a > 1e-12) & (t_side > 1e-6) & (np.abs(z_side - cz) <= cyl.height / 2)
    t = np.where(side_ok, t_side, np.inf)
    for zc in (cz + cyl.height / 2, cz - cyl.height / 2):  # caps
        with np.errstate(divide="ignore", invalid="ignore"):
            tc = (zc - o[2]) / d[:, 2]
        px, py = ox + tc * dx, oy + tc * dy
        cap_ok = (tc > 1e-6) & (px * px + py * py <= cyl.radius**2)
        t = np.where(cap_ok & (tc < t), tc, t)
    return t


def look_at(eye: NDArray | tuple, target: NDArray | tuple) -> NDArray[np.float64]:
    """T_world_cam of an optical camera (z forward, x right, y down) at `eye` looking at `target`."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass
class SyntheticScene:
    """A list of primitives; `render` ray-casts one frame. Ids are list positions."""

    primitives: list[Primitive] = field(default_factory=list)
    depth_noise: float = 0.0  # m, std of Gaussian depth noise (seeded per frame)
    seed: int = 0

    def add(self, p: Primitive) -> int:
        self.primitives.append(p)
        return len(self.primitives) - 1

    def replace(self, index: int, **changes: object) -> None:
        self.primitives[index] = replace(self.primitives[index], **changes)  # type: ignore[arg-type]

    def center_of(self, object_label: str, part_label: str | None = None) -> NDArray[np.float64]:
        """Mean centre of the primitives with these labels (ground truth)."""
        c = [
            p.center
            for p in self.primitives
            if p.object_label == object_label and (part_label is None or p.part_label == part_label)
        ]
        if not c:
            raise KeyError((object_label, part_label))
        return np.mean(np.asarray(c, float), axis=0)

    def render(
        self,
        T_world_cam: NDArray[np.float64],
        intrinsics: CameraIntrinsics,
        frame_id: str,
        stamp: float = 0.0,
        camera: str = "head",
        max_range: float = 10.0,
    ) -> RGBDFrame:
        K = intrinsics
        u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
        dirs_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1).reshape(-1, 3)
        R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
        d = dirs_cam @ R.T  # not normalised: t is then the optical-z depth
        best = np.full(len(d), np.inf)
        ids = np.full(len(d), -1, np.int32)
        for k, p in enumerate(self.primitives):
            t = _ray_box(o, d, p) if isinstance(p, Box) else _ray_cylinder(o, d, p)
            closer = t < best
            best[closer] = t[closer]
            ids[closer] = k
        miss = ~np.isfinite(best) | (best > max_range)
        depth = np.where(miss, 0.0, best)
        ids[miss] = -1
        if self.depth_noise > 0:
            rng = np.random.default_rng([self.seed, zlib.crc32(frame_id.encode())])
            depth = np.where(miss, 0.0, depth + rng.normal(0, self.depth_noise, depth.shape))
        colors = np.array([p.color for p in self.primitives] + [(0, 0, 0)], np.uint8)
        rgb = colors[ids].reshape(K.height, K.width, 3)
        labels = {k: (p.object_label, p.part_label) for k, p in enumerate(self.primitives)}
        return RGBDFrame(
            rgb=rgb,
            depth=depth.reshape(K.height, K.width).astype(np.float32),
            intrinsics=K,
            T_world_cam=T_world_cam,
            stamp=stamp,
            frame_id=frame_id,
            camera=camera,
            segmentation=Segmentation(ids.reshape(K.height, K.width), labels),
        )


def kitchen_scene() -> SyntheticScene:
    """A 6 x 5 m kitchen-like room: counter with a mug (body + handle), a bowl and a book, a
    table, a person and a lawn patch by the door. Floor at z = 0, room spans x, y in [0, 6] x [0, 5]."""
    s = SyntheticScene()
    s.add(Box("floor", "floor", (3, 2.5, -0.05), (6, 5, 0.1), (120, 110, 100)))
    s.add(Box("wall", "wall", (3, -0.05, 1.25), (6, 0.1, 2.5), (230, 230, 220)))
    s.add(Box("wall", "wall", (3, 5.05, 1.25), (6, 0.1, 2.5), (230, 230, 220)))
    s.add(Box("wall", "wall", (-0.05, 2.5, 1.25), (0.1, 5, 2.5), (230, 230, 220)))
    s.add(Box("wall", "wall", (6.05, 2.5, 1.25), (0.1, 5, 2.5), (230, 230, 220)))
    # Counter along the x = 6 wall.
    s.add(Box("kitchen counter", "counter top", (5.7, 2.5, 0.45), (0.6, 2.0, 0.9), (90, 70, 50)))
    # Mug on the counter: body 8 cm wide, handle on its -x side (facing the room).
    s.add(Cylinder("mug", "body", (5.6, 2.3, 0.95), 0.04, 0.10, (200, 30, 30)))
    s.add(Box("mug", "handle", (5.545, 2.3, 0.95), (0.03, 0.012, 0.06), (200, 30, 30)))
    s.add(Cylinder("bowl", "bowl", (5.6, 2.9, 0.93), 0.08, 0.06, (240, 240, 250)))
    s.add(Box("book", "book", (5.65, 1.9, 0.915), (0.15, 0.22, 0.03), (30, 60, 160)))
    # Table in the middle of the room: top and four legs.
    s.add(Box("table", "table top", (2.5, 2.5, 0.74), (1.2, 0.8, 0.04), (150, 110, 70)))
    for dx in (-0.55, 0.55):
        for dy in (-0.35, 0.35):
            s.add(Box("table", "leg", (2.5 + dx, 2.5 + dy, 0.36), (0.05, 0.05, 0.72), (150, 110, 70)))
    s.add(Box("person", "person", (3.8, 1.2, 0.85), (0.35, 0.45, 1.7), (60, 140, 60)))
    s.add(Box("lawn", "lawn", (1.0, 4.2, 0.005), (1.6, 1.2, 0.01), (40, 160, 40)))
    return s
