"""Wire format of the remote perception service: a JSON header plus raw numpy buffers.

    b"GEFFPV1\\n" | uint32 LE header length | header (UTF-8 JSON) | array bytes, back to back

The header's "arrays" lists each array's name, dtype (from a fixed set of plain numeric types)
and shape, in order. No pickle: nothing in a message can run code when decoded. Pure functions;
every malformed input raises `PerceptionError` saying what is wrong.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any, Mapping

import numpy as np

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation
from perception.types import Cluster, PerceptionError, QueryResult, SemanticGrid

MAGIC = b"GEFFPV1\n"
_DTYPES = {"bool", "uint8", "int8", "int16", "uint16", "int32", "uint32", "int64", "float16", "float32", "float64"}
MAX_HEADER = 1 << 24


def encode(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray] | None = None) -> bytes:
    """One message from a JSON-able header and named arrays."""
    arrays = dict(arrays or {})
    specs, buffers = [], []
    for name, a in arrays.items():
        a = np.asarray(a, order="C")  # (ascontiguousarray would turn 0-d into 1-d)
        if a.dtype.name not in _DTYPES:
            raise PerceptionError(f"codec: array {name!r} has unsupported dtype {a.dtype}")
        specs.append({"name": name, "dtype": a.dtype.name, "shape": list(a.shape)})
        buffers.append(a.tobytes())
    head = dict(header)
    head["arrays"] = specs
    try:
        text = json.dumps(head, allow_nan=False, separators=(",", ":")).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise PerceptionError(f"codec: header is not plain JSON: {exc}") from None
    return b"".join([MAGIC, struct.pack("<I", len(text)), text, *buffers])


def decode(data: bytes) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Inverse of `encode`; the arrays are read-only views of `data`."""
    data = bytes(data)
    if not data.startswith(MAGIC):
        raise PerceptionError("codec: not a perception message (bad magic)")
    if len(data) < len(MAGIC) + 4:
        raise PerceptionError("codec: message truncated before the header length")
    (n,) = struct.unpack_from("<I", data, len(MAGIC))
    start = len(MAGIC) + 4
    if n > MAX_HEADER or start + n > len(data):
        raise PerceptionError(f"codec: header length {n} exceeds the message ({len(data)} bytes)")
    try:
        header = json.loads(data[start : start + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PerceptionError(f"codec: header is not valid JSON: {exc}") from None
    if not isinstance(header, dict) or not isinstance(header.get("arrays"), list):
        raise PerceptionError("codec: header must be an object with an 'arrays' list")
    offset = start + n
    arrays: dict[str, np.ndarray] = {}
    for i, spec in enumerate(header.pop("arrays")):
        try:
            name, dtype, shape = spec["name"], spec["dtype"], tuple(int(s) for s in spec["shape"])
        except (KeyError, TypeError, ValueError):
            raise PerceptionError(f"codec: arrays[{i}] needs name, dtype and shape") from None
        if dtype not in _DTYPES or any(s < 0 for s in shape):
            raise PerceptionError(f"codec: arrays[{i}] ({name!r}) has bad dtype {dtype!r} or shape {shape}")
        size = math.prod(shape) * np.dtype(dtype).itemsize
        if offset + size > len(data):
            raise PerceptionError(f"codec: array {name!r} runs past the end of the message")
        arrays[name] = np.frombuffer(data, dtype=dtype, count=math.prod(shape), offset=offset).reshape(shape)
        offset += size
    if offset != len(data):
        raise PerceptionError(f"codec: {len(data) - offset} trailing bytes after the arrays")
    return header, arrays


# -- the service's values ---------------------------------------------------------------------
def frame_parts(frame: RGBDFrame) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    K = frame.intrinsics
    header: dict[str, Any] = {
        "frame_id": frame.frame_id,
        "stamp": float(frame.stamp),
        "camera": frame.camera,
        "intrinsics": [K.width, K.height, K.fx, K.fy, K.cx, K.cy],
    }
    arrays = {"rgb": frame.rgb, "depth": frame.depth, "T_world_cam": np.asarray(frame.T_world_cam)}
    if frame.segmentation is not None:
        header["labels"] = [[int(k), str(v[0]), str(v[1])] for k, v in frame.segmentation.labels.items()]
        arrays["seg_ids"] = frame.segmentation.ids
    return header, arrays


def frame_from_parts(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> RGBDFrame:
    try:
        w, h, fx, fy, cx, cy = header["intrinsics"]
        seg = None
        if "seg_ids" in arrays:
            seg = Segmentation(arrays["seg_ids"], {int(k): (str(o), str(p)) for k, o, p in header.get("labels", [])})
        return RGBDFrame(
            rgb=arrays["rgb"],
            depth=arrays["depth"],
            intrinsics=CameraIntrinsics(int(w), int(h), float(fx), float(fy), float(cx), float(cy)),
            T_world_cam=np.array(arrays["T_world_cam"]),
            stamp=float(header["stamp"]),
            frame_id=header["frame_id"],
            camera=header["camera"],
            segmentation=seg,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise PerceptionError(f"codec: malformed frame message ({exc!r})") from None


def clusters_parts(clusters: list[Cluster]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    header = {"clusters": [{"label": c.label, "n_points": c.n_points, "score": c.score} for c in clusters]}
    k = len(clusters)
    arrays = {
        "centroid": np.array([c.centroid for c in clusters], np.float64).reshape(k, 3),
        "extent": np.array([c.extent for c in clusters], np.float64).reshape(k, 3),
        "lower": np.array([c.lower for c in clusters], np.float64).reshape(k, 3),
        "upper": np.array([c.upper for c in clusters], np.float64).reshape(k, 3),
        "points": np.concatenate([np.asarray(c.points, np.float64).reshape(-1, 3) for c in clusters])
        if clusters
        else np.zeros((0, 3)),
        "sizes": np.array([len(c.points) for c in clusters], np.int64),
    }
    return header, arrays


def clusters_from_parts(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> list[Cluster]:
    try:
        bounds = np.cumsum(np.concatenate([[0], arrays["sizes"]])).astype(int)
        return [
            Cluster(
                centroid=np.array(arrays["centroid"][i]),
                extent=np.array(arrays["extent"][i]),
                lower=np.array(arrays["lower"][i]),
                upper=np.array(arrays["upper"][i]),
                n_points=int(meta["n_points"]),
                score=float(meta["score"]),
                label=str(meta["label"]),
                points=np.array(arrays["points"][bounds[i] : bounds[i + 1]]),
            )
            for i, meta in enumerate(header["clusters"])
        ]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise PerceptionError(f"codec: malformed clusters message ({exc!r})") from None


def query_parts(result: QueryResult) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    return {}, {"points": result.points, "scores": result.scores}


def query_from_parts(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> QueryResult:
    try:
        return QueryResult(np.array(arrays["points"], np.float64), np.array(arrays["scores"], np.float64))
    except KeyError as exc:
        raise PerceptionError(f"codec: malformed query message (missing {exc})") from None


def grid_parts(grid: SemanticGrid) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    header = {
        "origin_x": grid.origin_x,
        "origin_y": grid.origin_y,
        "resolution": grid.resolution,
        "stamp": grid.stamp,
    }
    arrays = {"occupancy": grid.occupancy, "known": grid.known, "features": grid.features, "cost": grid.cost}
    return header, arrays


def grid_from_parts(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> SemanticGrid:
    try:
        return SemanticGrid(
            origin_x=float(header["origin_x"]),
            origin_y=float(header["origin_y"]),
            resolution=float(header["resolution"]),
            occupancy=np.array(arrays["occupancy"]),
            known=np.array(arrays["known"]),
            features=np.array(arrays["features"]),
            cost=np.array(arrays["cost"]),
            stamp=float(header["stamp"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise PerceptionError(f"codec: malformed grid message ({exc!r})") from None


def affordance_parts(affordances: Mapping[str, float] | None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Affordance costs go as an array: JSON has no infinity, and lethal is `inf`."""
    if affordances is None:
        return {"affordances": None}, {}
    names = list(affordances)
    return {"affordances": names}, {"affordance_costs": np.array([float(affordances[n]) for n in names], np.float64)}


def affordance_from_parts(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> dict[str, float] | None:
    names = header.get("affordances")
    if names is None:
        return None
    costs = arrays.get("affordance_costs")
    if costs is None or len(costs) != len(names):
        raise PerceptionError("codec: affordance names and costs differ in length")
    return {str(n): float(c) for n, c in zip(names, costs)}
