"""RealSenseCamera: a clear error without the extra; frame conversion against a fake library."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from drivers.clock import SimClock
from drivers.realsense import RealSenseCamera, RealSenseError


def test_missing_library_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(RealSenseError, match=r"geff-mm\[realsense\]"):
        RealSenseCamera()


def _fake_rs(width: int, height: int) -> types.ModuleType:
    rs = types.ModuleType("pyrealsense2")
    rs.stream = types.SimpleNamespace(color="color", depth="depth")
    rs.format = types.SimpleNamespace(rgb8="rgb8", z16="z16")
    intr = types.SimpleNamespace(width=width, height=height, fx=300.0, fy=301.0, ppx=159.5, ppy=119.5)

    class Frame:
        def __init__(self, data: np.ndarray) -> None:
            self._data = data

        def get_data(self) -> np.ndarray:
            return self._data

        def __bool__(self) -> bool:
            return True

    class FrameSet:
        def get_color_frame(self) -> Frame:
            return Frame(np.full((height, width, 3), 7, np.uint8))

        def get_depth_frame(self) -> Frame:
            d = np.full((height, width), 1500, np.uint16)
            d[0, 0] = 0
            return Frame(d)

    class Profile:
        def get_device(self):  # type: ignore[no-untyped-def]
            return types.SimpleNamespace(
                first_depth_sensor=lambda: types.SimpleNamespace(get_depth_scale=lambda: 0.001)
            )

        def get_stream(self, _):  # type: ignore[no-untyped-def]
            return types.SimpleNamespace(
                as_video_stream_profile=lambda: types.SimpleNamespace(get_intrinsics=lambda: intr)
            )

    class Pipeline:
        stopped = False

        def start(self, config):  # type: ignore[no-untyped-def]
            return Profile()

        def wait_for_frames(self, timeout_ms: int) -> FrameSet:
            return FrameSet()

        def stop(self) -> None:
            Pipeline.stopped = True

    class Config:
        def enable_stream(self, *a) -> None:  # type: ignore[no-untyped-def]
            pass

        def enable_device(self, serial: str) -> None:
            pass

    rs.pipeline, rs.config = Pipeline, Config
    rs.align = lambda stream: types.SimpleNamespace(process=lambda frames: frames)
    rs.Pipeline = Pipeline
    return rs


def test_frames_are_converted_to_metres_with_pose_and_intrinsics(monkeypatch: pytest.MonkeyPatch) -> None:
    rs = _fake_rs(320, 240)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    T = np.eye(4)
    T[:3, 3] = (1.0, 2.0, 0.5)
    clock = SimClock(3.0)
    with RealSenseCamera("wrist", pose=lambda: T, clock=clock) as camera:
        assert camera.name == "wrist" and callable(camera.capture)  # the Camera protocol
        frame = camera.capture()
        assert frame.camera == "wrist" and frame.frame_id == "wrist-0" and frame.stamp == 3.0
        assert frame.rgb.shape == (240, 320, 3) and frame.depth.dtype == np.float32
        assert frame.depth[1, 1] == pytest.approx(1.5) and frame.depth[0, 0] == 0.0
        assert camera.intrinsics.fx == 300.0 and camera.intrinsics.cy == 119.5
        np.testing.assert_array_equal(frame.T_world_cam, T)
        assert camera.capture().frame_id == "wrist-1"
    assert rs.Pipeline.stopped
