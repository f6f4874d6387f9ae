"""Analytic scenes for tests and development: a room with boxes and spheres, ray-cast exactly.

Not the project's simulator (that is `sim/`, which perception must not import): a dependency-free
source of posed RGB-D frames with segmentation whose ground-truth geometry is known in closed
form, so the model's rendering and SDF can be checked against it. Also a tiny label-embedding
teacher (random unit vector per label, patch-averaged like MaskCLIP) for the same purpose.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation


@dataclass(frozen=True)
class Box:
    """Axis-aligned box: centre (3,) and half sizes (3,), m."""

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    colour: tuple[int, int, int]
    label: tuple[str, str]


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float]
    radius: float
    colour: tuple[int, int, int]
    label: tuple[str, str]


@dataclass(frozen=True)
class Scene:
    """A closed room [0, size] (floor at z = 0) holding boxes and spheres."""

    size: tuple[float, float, float]
    boxes: tuple[Box, ...] = ()
    spheres: tuple[Sphere, ...] = ()
    room_colours: dict[str, tuple[int, int, int]] = field(
        default_factory=lambda: {"floor": (140, 120, 90), "wall": (200, 200, 190), "ceiling": (230, 230, 230)}
    )

    def sdf(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Exact signed distance (m) of (N, 3) points to the scene's surfaces, + in free space."""
        size = np.asarray(self.size)
        inside_room = np.min(np.concatenate([p, size - p], axis=1), axis=1)
        d = inside_room
        for b in self.boxes:
            q = np.abs(p - np.asarray(b.centre)) - np.asarray(b.half)
            box = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
            d = np.minimum(d, box)
        for s in self.spheres:
            d = np.minimum(d, np.linalg.norm(p - np.asarray(s.centre), axis=1) - s.radius)
        return d


def random_scene(seed: int, n_boxes: int = 5, n_spheres: int = 3) -> Scene:
    """A 4 x 4 x 2.5 m room with random tables, crates and balls (seeded)."""
    rng = np.random.default_rng(seed)
    names = ["crate", "table", "cabinet", "box", "shelf", "chair", "bin"]
    balls = ["ball", "globe", "melon", "orb"]
    boxes, spheres = [], []
    for i in range(n_boxes):
        half = rng.uniform([0.1, 0.1, 0.1], [0.5, 0.5, 0.5])
        c = (rng.uniform(0.6, 3.4), rng.uniform(0.6, 3.4), half[2])
        boxes.append(
            Box(tuple(c), tuple(half), tuple(int(v) for v in rng.integers(20, 235, 3)), (names[i % len(names)],) * 2)
        )
    for i in range(n_spheres):
        r = float(rng.uniform(0.1, 0.3))
        c = (rng.uniform(0.6, 3.4), rng.uniform(0.6, 3.4), float(rng.uniform(r, 1.2)))
        spheres.append(
            Sphere(tuple(c), r, tuple(int(v) for v in rng.integers(20, 235, 3)), (balls[i % len(balls)],) * 2)
        )
    return Scene((4.0, 4.0, 2.5), tuple(boxes), tuple(spheres))


def look_at(eye: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """T_world_cam for an optical camera (z forward, x right, y down) at `eye` facing `target`."""
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    T = np.eye(4)
    T[:3, :3] = np.stack([right, down, f], axis=1)
    T[:3, 3] = eye
    return T


def render(
    scene: Scene,
    T_world_cam: NDArray[np.float64],
    intrinsics: CameraIntrinsics,
    frame_id: str = "synthetic",
    stamp: float = 0.0,
) -> RGBDFrame:
    """Exact ray cast: z-depth, Lambert-ish colour from face normals, segmentation ids."""
    H, W = intrinsics.height, intrinsics.width
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    d_cam = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u)], -1)
    d = d_cam.reshape(-1, 3) @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    n_rays = d.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        # Room: exit through the inside of [0, size].
        t1, t2 = (0 - o) * inv, (np.asarray(scene.size) - o) * inv
        tmax = np.maximum(t1, t2)
        best_t = tmax.min(axis=1)
        axis = tmax.argmin(axis=1)
        normal = np.zeros((n_rays, 3))
        normal[np.arange(n_rays), axis] = -np.sign(d[np.arange(n_rays), axis])
        labels = {0: ("floor", "floor"), 1: ("wall", "wall"), 2: ("ceiling", "ceiling")}
        ids = np.where(axis == 2, np.where(d[:, 2] < 0, 0, 2), 1)
        colours = {0: scene.room_colours["floor"], 1: scene.room_colours["wall"], 2: scene.room_colours["ceiling"]}
        next_id = 3
        for b in scene.boxes:
            lo, hi = np.asarray(b.centre) - b.half, np.asarray(b.centre) + b.half
            a1, a2 = (lo - o) * inv, (hi - o) * inv
            tn = np.minimum(a1, a2)
            tnear, tfar = tn.max(axis=1), np.maximum(a1, a2).min(axis=1)
            hit = (tnear <= tfar) & (tnear > 1e-6) & (tnear < best_t)
            ax = tn.argmax(axis=1)
            best_t = np.where(hit, tnear, best_t)
            nb = np.zeros((n_rays, 3))
            nb[np.arange(n_rays), ax] = -np.sign(d[np.arange(n_rays), ax])
            normal = np.where(hit[:, None], nb, normal)
            ids = np.where(hit, next_id, ids)
            labels[next_id], colours[next_id] = b.label, b.colour
            next_id += 1
        for s in scene.spheres:
            oc = o - np.asarray(s.centre)
            a = (d * d).sum(1)
            bq = 2 * (d @ oc)
            disc = bq * bq - 4 * a * (oc @ oc - s.radius**2)
            t = (-bq - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            hit = (disc > 0) & (t > 1e-6) & (t < best_t)
            best_t = np.where(hit, t, best_t)
            p = o + t[:, None] * d
            normal = np.where(hit[:, None], (p - s.centre) / s.radius, normal)
            ids = np.where(hit, next_id, ids)
            labels[next_id], colours[next_id] = s.label, s.colour
            next_id += 1
    dn = d / np.linalg.norm(d, axis=1, keepdims=True)
    shade = 0.55 + 0.45 * np.abs((normal * dn).sum(1))
    palette = np.zeros((next_id, 3))
    for k, c in colours.items():
        palette[k] = c
    rgb = np.clip(palette[ids] * shade[:, None], 0, 255).astype(np.uint8).reshape(H, W, 3)
    depth = best_t.reshape(H, W).astype(np.float32)  # d has z = 1 in the camera: t is z-depth
    seg = Segmentation(ids.reshape(H, W).astype(np.int32), labels)
    return RGBDFrame(rgb, depth, intrinsics, T_world_cam, stamp, frame_id, "head", seg)


def orbit_sequence(
    scene: Scene, n_frames: int, seed: int, intrinsics: CameraIntrinsics | None = None, step_deg: float = 6.0
) -> list[RGBDFrame]:
    """A camera walking an arc inside the room, looking across it: adjacent frames overlap."""
    rng = np.random.default_rng(seed)
    intr = intrinsics or CameraIntrinsics.from_hfov(128, 96, 87.0)
    cx, cy = scene.size[0] / 2, scene.size[1] / 2
    radius = rng.uniform(1.0, 1.6)
    phase = rng.uniform(0, 2 * np.pi)
    height = rng.uniform(0.6, 1.5)
    frames = []
    for i in range(n_frames):
        ang = phase + np.deg2rad(step_deg) * i
        eye = np.array([cx + radius * np.cos(ang), cy + radius * np.sin(ang), height])
        look = np.array([cx - 1.5 * np.cos(ang + 0.6), cy - 1.5 * np.sin(ang + 0.6), rng.uniform(0.2, 0.8)])
        frames.append(render(scene, look_at(eye, look), intr, f"syn{seed}_{i}", 0.2 * i))
    return frames


def label_vector(label: str, dim: int) -> NDArray[np.float32]:
    """A deterministic random unit vector for a label (stable across runs and machines)."""
    seed = int.from_bytes(hashlib.sha256(label.encode()).digest()[:8], "little")
    v = np.random.default_rng(seed).standard_normal(dim).astype(np.float32)
    return v / np.linalg.norm(v)


def label_teacher(frame: RGBDFrame, dim: int = 384, patch: int = 8) -> NDArray[np.float32]:
    """MaskCLIP-like coarse features from segmentation: label vectors averaged over patches.

    Returns (H/patch, W/patch, dim) unit vectors. For tests; the project's simulated teacher
    lives in `perception` and embeds labels with the real text encoder.
    """
    if frame.segmentation is None:
        raise ValueError(f"label_teacher: frame {frame.frame_id} has no segmentation")
    ids = frame.segmentation.ids
    H, W = ids.shape
    table = np.zeros((max(max(frame.segmentation.labels), int(ids.max())) + 2, dim), np.float32)
    for k, (obj, _part) in frame.segmentation.labels.items():
        table[k] = label_vector(obj, dim)
    f = table[ids]  # -1 -> last row (zeros)
    h, w = H // patch, W // patch
    f = f[: h * patch, : w * patch].reshape(h, patch, w, patch, dim).mean(axis=(1, 3))
    return f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), 1e-6)
