"""Frames for perception tests: the analytic kitchen (perception.synthetic) and the MuJoCo worlds.

Tests may use `sim/` (perception itself never does). `SimScanner` renders the simulated head
camera from base poses along a scan path (teleporting the base) and the wrist camera from any
pose, with the simulator's ray caster, segmentation and a seeded depth noise.
"""

from __future__ import annotations

import zlib

import mujoco
import numpy as np

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation
from perception.synthetic import SyntheticScene, look_at

HEAD_K = CameraIntrinsics.from_hfov(320, 240, 87.0)
WRIST_K = CameraIntrinsics.from_hfov(320, 240, 70.0)


def synthetic_scan(scene: SyntheticScene, prefix: str = "s") -> list[RGBDFrame]:
    """Head frames through the analytic kitchen, then close views of the counter."""
    frames = []
    i = 0
    for x in np.linspace(1.0, 4.5, 5):
        for target in [(5.7, 2.5, 0.9), (2.5, 2.5, 0.7), (3.8, 1.2, 0.9), (1.0, 4.2, 0.0)]:
            eye = (x, 2.0 + 0.3 * np.sin(x), 1.0)
            if np.linalg.norm(np.subtract(target[:2], eye[:2])) < 0.5:
                continue
            frames.append(scene.render(look_at(eye, target), HEAD_K, f"{prefix}{i}", stamp=0.2 * i))
            i += 1
    for y in np.linspace(1.9, 2.7, 4):
        frames.append(scene.render(look_at((4.8, y, 1.1), (5.6, 2.4, 0.9)), HEAD_K, f"{prefix}{i}", stamp=0.2 * i))
        i += 1
    return frames


def wrist_views(
    scene: SyntheticScene, target: np.ndarray, n: int = 5, prefix: str = "w", t0: float = 10.0
) -> list[RGBDFrame]:
    """Close wrist-camera views (about 0.27 m) around the -x side of `target`."""
    out = []
    for k, ang in enumerate(np.linspace(-0.8, 0.8, n)):
        eye = target + np.array([-0.25 * np.cos(ang), 0.25 * np.sin(ang), 0.12])
        out.append(scene.render(look_at(eye, target), WRIST_K, f"{prefix}{k}", stamp=t0 + k, camera="wrist"))
    return out


class SimScanner:
    """Renders posed frames from a MuJoCo world (sim/), for tests only."""

    def __init__(self, world: str, seed: int = 0) -> None:
        from sim.cameras import head_camera, wrist_camera
        from sim.catalog import load_world
        from sim.world import SimWorld

        self.world = SimWorld(load_world(world))
        self.head = head_camera(self.world, HEAD_K)
        self.wrist = wrist_camera(self.world, WRIST_K)
        self.seed = seed
        self.count = 0

    def _frame(self, cam, T: np.ndarray, name: str) -> RGBDFrame:  # type: ignore[no-untyped-def]
        img = cam.cast(T)
        b = self.world.built
        segment = np.append(b.geom_segment, -1).astype(np.int32)
        ids = segment[img.geom]
        self.count += 1
        frame_id = f"{name}-{self.count:05d}"
        rng = np.random.default_rng([self.seed, zlib.crc32(frame_id.encode())])
        depth = img.depth.astype(np.float64)
        depth = np.where(depth > 0, depth + rng.normal(0, 1, depth.shape) * 0.0015 * depth**2, 0.0)
        depth = np.where((depth >= 0.07) & (depth <= 8.0), depth, 0.0)  # the sensors' range, as in sim
        rgba = self.world.model.geom_rgba[:, :3]
        rgb = np.where((img.geom >= 0)[..., None], rgba[np.maximum(img.geom, 0)] * 255, 0).astype(np.uint8)
        return RGBDFrame(
            rgb=rgb,
            depth=depth.astype(np.float32),
            intrinsics=cam.intrinsics,
            T_world_cam=T,
            stamp=float(self.world.time),
            frame_id=frame_id,
            camera=name,
            segmentation=Segmentation(ids, dict(b.segment_labels)),
        )

    def place_base(self, x: float, y: float, yaw: float) -> None:
        q = self.world.data.qpos
        q[self.world.built.base_qpos] = [x, y, yaw]
        mujoco.mj_forward(self.world.model, self.world.data)

    def head_frame(self, x: float, y: float, yaw: float) -> RGBDFrame:
        """The head camera with the base teleported to (x, y, yaw)."""
        self.place_base(x, y, yaw)
        return self._frame(self.head, self.head.T_world_cam(), "head")

    def wrist_frame(self, eye: np.ndarray, target: np.ndarray) -> RGBDFrame:
        """The wrist camera placed at `eye` looking at `target`."""
        return self._frame(self.wrist, look_at(eye, target), "wrist")

    def part_center(self, instance: str, part: str) -> np.ndarray:
        """Mean world position of the geoms of one instance's part (ground truth)."""
        b = self.world.built
        geoms = [
            g
            for g, seg in enumerate(b.geom_segment)
            if seg >= 0 and b.segment_instances[seg] == instance and b.segment_labels[seg][1] == part
        ]
        assert geoms, (instance, part)
        return self.world.data.geom_xpos[geoms].mean(axis=0)

    def object_center(self, instance: str) -> np.ndarray:
        b = self.world.built
        geoms = [g for g, seg in enumerate(b.geom_segment) if seg >= 0 and b.segment_instances[seg] == instance]
        return self.world.data.geom_xpos[geoms].mean(axis=0)
