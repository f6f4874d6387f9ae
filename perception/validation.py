"""Checks on what enters the perception service; every failure names the frame and the field."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation
from drivers.transforms import is_rigid
from perception.types import Cluster, PerceptionError


def check_frame(frame: object, cameras: Sequence[str]) -> RGBDFrame:
    """Raise `PerceptionError` unless `frame` is a well-formed posed RGB-D frame.

    Depth follows the project convention: 0 or NaN marks an invalid pixel; +inf or negative
    depth is an error, and so is a frame with no valid depth at all.
    """
    if not isinstance(frame, RGBDFrame):
        raise PerceptionError(f"integrate: expected an RGBDFrame, got {type(frame).__name__}")
    fid = frame.frame_id
    if not isinstance(fid, str) or not fid:
        raise PerceptionError(f"integrate: frame_id must be a non-empty string, got {fid!r}")
    where = f"frame {fid}"
    if frame.camera not in cameras:
        raise PerceptionError(f"{where}: unknown camera {frame.camera!r} (configured: {', '.join(cameras)})")
    K = frame.intrinsics
    if not isinstance(K, CameraIntrinsics):
        raise PerceptionError(f"{where}: intrinsics must be CameraIntrinsics, got {type(K).__name__}")
    if not all(np.isfinite([K.fx, K.fy, K.cx, K.cy])) or K.fx <= 0 or K.fy <= 0:
        raise PerceptionError(f"{where}: intrinsics fx, fy must be finite and > 0 (got {K.fx}, {K.fy})")
    rgb, depth = frame.rgb, frame.depth
    if not isinstance(depth, np.ndarray) or depth.dtype != np.float32 or depth.ndim != 2:
        raise PerceptionError(
            f"{where}: depth must be an H x W float32 array, got "
            f"{getattr(depth, 'dtype', type(depth).__name__)} shape {getattr(depth, 'shape', None)}"
        )
    H, W = depth.shape
    if H * W > MAX_FRAME_PIXELS:
        raise PerceptionError(f"{where}: {W}x{H} pixels; frames are limited to {MAX_FRAME_PIXELS} pixels")
    if (K.height, K.width) != (H, W):
        raise PerceptionError(f"{where}: depth is {H}x{W} (HxW) but intrinsics say {K.height}x{K.width}")
    if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.shape != (H, W, 3):
        raise PerceptionError(
            f"{where}: rgb must be a {H}x{W}x3 uint8 array, got "
            f"{getattr(rgb, 'dtype', type(rgb).__name__)} shape {getattr(rgb, 'shape', None)}"
        )
    with np.errstate(invalid="ignore"):
        if np.any(np.isposinf(depth)) or np.any(depth < 0):
            raise PerceptionError(f"{where}: depth has +inf or negative values (invalid pixels are 0 or NaN)")
        if not np.any(np.isfinite(depth) & (depth > 0)):
            raise PerceptionError(f"{where}: depth has no valid pixel (all 0 or NaN)")
    T = frame.T_world_cam
    if not isinstance(T, np.ndarray) or T.shape != (4, 4) or not is_rigid(T):
        raise PerceptionError(f"{where}: T_world_cam is not a rigid 4x4 transform")
    if not np.isfinite(frame.stamp):
        raise PerceptionError(f"{where}: stamp must be finite, got {frame.stamp}")
    seg = frame.segmentation
    if seg is not None:
        if not isinstance(seg, Segmentation):
            raise PerceptionError(f"{where}: segmentation must be a Segmentation, got {type(seg).__name__}")
        ids = seg.ids
        if not isinstance(ids, np.ndarray) or ids.shape != (H, W) or not np.issubdtype(ids.dtype, np.integer):
            raise PerceptionError(
                f"{where}: segmentation.ids must be an {H}x{W} integer array, got "
                f"{getattr(ids, 'dtype', None)} shape {getattr(ids, 'shape', None)}"
            )
        for key, value in seg.labels.items():
            if not (isinstance(value, tuple) and len(value) == 2 and all(isinstance(x, str) and x for x in value)):
                raise PerceptionError(
                    f"{where}: segmentation.labels[{key}] must be (object_label, part_label), got {value!r}"
                )
    return frame


#: Texts one call may embed: each costs a text-encoder pass and a relevance column per point.
MAX_TEXTS = 64
#: Characters per text (a mission's texts are limited to 200 too).
MAX_TEXT_CHARS = 200
#: Pixels per frame: a 1920 x 1080 camera; a bigger frame is not from the robot's cameras.
MAX_FRAME_PIXELS = 1920 * 1080


def check_texts(texts: object, what: str, allow_empty: bool = False) -> list[str]:
    """A list of at most MAX_TEXTS non-empty strings of at most MAX_TEXT_CHARS characters (a
    single string is an error: it would iterate characters)."""
    if isinstance(texts, str) or not isinstance(texts, (list, tuple)):
        raise PerceptionError(f"{what}: expected a list of strings, got {type(texts).__name__} {_short(texts)}")
    if len(texts) > MAX_TEXTS:
        raise PerceptionError(f"{what}: {len(texts)} texts; one call takes at most {MAX_TEXTS}")
    out = []
    for i, t in enumerate(texts):
        if not isinstance(t, str) or not t.strip():
            raise PerceptionError(f"{what}[{i}]: must be a non-empty string, got {_short(t)}")
        if len(t) > MAX_TEXT_CHARS:
            raise PerceptionError(f"{what}[{i}]: {len(t)} characters; texts are limited to {MAX_TEXT_CHARS}")
        out.append(t.strip())
    if not out and not allow_empty:
        raise PerceptionError(f"{what}: needs at least one text")
    return out


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_points(points: object, what: str) -> np.ndarray:
    """(N, 3) finite float array."""
    a = np.asarray(points)
    if a.ndim == 1 and a.shape == (3,):
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3 or not np.issubdtype(a.dtype, np.floating):
        raise PerceptionError(f"{what}: expected an (N, 3) float array, got {a.dtype} shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise PerceptionError(f"{what}: points must be finite")
    return a.astype(np.float64, copy=False)


def check_positive(value: object, what: str, integer: bool = False) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PerceptionError(f"{what}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0 or (integer and v != int(v)):
        raise PerceptionError(f"{what}: expected a positive {'integer' if integer else 'number'}, got {value!r}")
    return v


def check_cluster(cluster: object) -> Cluster:
    if not isinstance(cluster, Cluster):
        raise PerceptionError(f"query_part: cluster must be a Cluster from locate, got {type(cluster).__name__}")
    for name in ("lower", "upper", "centroid"):
        a = np.asarray(getattr(cluster, name), dtype=np.float64)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise PerceptionError(f"query_part: cluster.{name} must be 3 finite numbers")
    return cluster
