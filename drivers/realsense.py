"""An Intel RealSense RGB-D camera as a `drivers.camera.Camera` (optional extra `realsense`).

`pyrealsense2` is imported when a camera is opened, so the rest of the project runs without it.
Depth is aligned to the colour image, converted to metres (0 where invalid). The camera pose
comes from a callable (visual-inertial odometry for the head camera, arm forward kinematics for
the wrist camera) returning `T_world_cam` in the optical convention.
"""

from __future__ import annotations

import itertools
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from drivers.camera import CameraIntrinsics, RGBDFrame
from drivers.clock import Clock, WallClock

PoseSource = Callable[[], NDArray[np.float64]]


class RealSenseError(RuntimeError):
    """The RealSense library is missing, the device cannot be opened, or a frame did not come."""


def _import_pyrealsense() -> Any:
    try:
        import pyrealsense2 as rs  # type: ignore[import-not-found]
    except ImportError as exc:
        raise RealSenseError(
            "RealSenseCamera needs pyrealsense2; install the extra: pip install 'geff-mm[realsense]'"
        ) from exc
    return rs


class RealSenseCamera:
    """One RealSense device streaming colour (rgb8) and depth (z16) at `width` x `height` @ `fps`.

    name: the `camera` field of the frames ("head", "wrist"). serial: pick a device by serial
    number (None = the first). pose: returns T_world_cam (4x4) at capture time (default identity).
    """

    def __init__(self, name: str = "head", *, serial: str | None = None, width: int = 640, height: int = 480,
                 fps: int = 30, pose: PoseSource | None = None, clock: Clock | None = None,
                 timeout_s: float = 1.0) -> None:  # fmt: skip
        self._rs = _import_pyrealsense()
        rs = self._rs
        self.name = name
        self._pose = pose
        self._clock = clock or WallClock()
        self._timeout_ms = int(timeout_s * 1000)
        self._pipeline = rs.pipeline()
        config = rs.config()
        if serial is not None:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        try:
            profile = self._pipeline.start(config)
        except RuntimeError as exc:
            raise RealSenseError(f"RealSenseCamera {name!r}: cannot start device {serial or '(first)'}: {exc}") from exc
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._align = rs.align(rs.stream.color)
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.intrinsics = CameraIntrinsics(int(intr.width), int(intr.height), float(intr.fx), float(intr.fy),
                                           float(intr.ppx), float(intr.ppy))  # fmt: skip
        self._counter = itertools.count()
        self._open = True

    def capture(self) -> RGBDFrame:
        """The next aligned colour + depth pair (blocks at most `timeout_s`)."""
        if not self._open:
            raise RealSenseError(f"RealSenseCamera {self.name!r}: closed")
        try:
            frames = self._pipeline.wait_for_frames(self._timeout_ms)
        except RuntimeError as exc:
            raise RealSenseError(
                f"RealSenseCamera {self.name!r}: no frame within {self._timeout_ms} ms: {exc}"
            ) from exc
        aligned = self._align.process(frames)
        color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
        if not color or not depth:
            raise RealSenseError(f"RealSenseCamera {self.name!r}: incomplete frame set")
        rgb = (
            np.asarray(color.get_data(), dtype=np.uint8)
            .reshape(self.intrinsics.height, self.intrinsics.width, 3)
            .copy()
        )
        raw = np.asarray(depth.get_data(), dtype=np.uint16).reshape(self.intrinsics.height, self.intrinsics.width)
        depth_m = raw.astype(np.float32) * np.float32(self._depth_scale)  # 0 stays 0 = invalid
        T = np.eye(4) if self._pose is None else np.asarray(self._pose(), dtype=np.float64)
        if T.shape != (4, 4):
            raise RealSenseError(f"RealSenseCamera {self.name!r}: pose source returned shape {T.shape}, need (4, 4)")
        return RGBDFrame(rgb=rgb, depth=depth_m, intrinsics=self.intrinsics, T_world_cam=T, stamp=self._clock.now(),
                         frame_id=f"{self.name}-{next(self._counter)}", camera=self.name)  # fmt: skip

    def close(self) -> None:
        if self._open:
            self._open = False
            self._pipeline.stop()

    def __enter__(self) -> "RealSenseCamera":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
