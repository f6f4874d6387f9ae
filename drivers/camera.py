"""Posed RGB-D frames and the camera interface.

Frames use the optical convention (z forward, x right, y down); `T_world_cam` maps camera
optical coordinates to the world (`map`) frame. Depth is metres, 0 or NaN where invalid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics, pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> "CameraIntrinsics":
        """Square pixels, principal point at the centre, horizontal field of view in degrees."""
        fx = (width / 2.0) / np.tan(np.deg2rad(hfov_deg) / 2.0)
        return cls(width, height, fx, fx, (width - 1) / 2.0, (height - 1) / 2.0)

    def matrix(self) -> NDArray[np.float64]:
        """3x3 K matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass(frozen=True)
class Segmentation:
    """Per-pixel instance ids and what they mean (simulation only; real cameras have none).

    `ids` is H x W int32, -1 where nothing was hit. `labels[id] = (object_label, part_label)`,
    e.g. (`"mug"`, `"handle"`); for things without parts the part label repeats the object's.
    """

    ids: NDArray[np.int32]
    labels: Mapping[int, tuple[str, str]]


@dataclass(frozen=True)
class RGBDFrame:
    """One posed RGB-D image.

    rgb: H x W x 3 uint8. depth: H x W float32, metres. stamp: s on the run's clock.
    camera: which camera produced it ("head", "wrist", ...). frame_id: unique per frame.
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    T_world_cam: NDArray[np.float64]
    stamp: float
    frame_id: str
    camera: str = "head"
    segmentation: Segmentation | None = field(default=None, compare=False)


class Camera(Protocol):
    """Anything that produces posed RGB-D frames."""

    name: str
    intrinsics: CameraIntrinsics

    def capture(self) -> RGBDFrame:
        """Grab the latest frame (blocking at most one frame period)."""
        ...
