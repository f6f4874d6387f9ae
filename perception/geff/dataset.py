"""Turn posed frame sequences into training tensors (teacher features computed once per frame)."""

from __future__ import annotations

from typing import Iterable, Sequence

from drivers.camera import RGBDFrame
from perception.geff import synthetic
from perception.geff.config import GeffConfig
from perception.geff.encoder import FrameTensors, prepare_frame
from perception.teachers import Teacher


def prepare_sequences(
    sequences: Iterable[Sequence[RGBDFrame]], teacher: Teacher | None, config: GeffConfig
) -> list[list[FrameTensors]]:
    """Each frame at the working resolution, with the teacher's features (None without teacher)."""
    out = []
    for seq in sequences:
        out.append([prepare_frame(f, config, None if teacher is None else teacher.features(f).features) for f in seq])
    return out


def synthetic_frame_sequences(
    n_sequences: int, frames_per_sequence: int, seed: int, width: int = 160, height: int = 120
) -> list[list[RGBDFrame]]:
    """Orbit sequences through random analytic rooms (`perception.geff.synthetic`)."""
    from drivers.camera import CameraIntrinsics

    intr = CameraIntrinsics.from_hfov(width, height, 87.0)
    return [
        synthetic.orbit_sequence(synthetic.random_scene(seed * 1000 + i), frames_per_sequence, seed * 1000 + i, intr)
        for i in range(n_sequences)
    ]


def save_frames(path, frames: Sequence[RGBDFrame]) -> None:  # type: ignore[no-untyped-def]
    """Frames (same size) with their segmentation to one compressed .npz (no pickle)."""
    import json

    import numpy as np

    labels = [{str(k): list(v) for k, v in (f.segmentation.labels.items() if f.segmentation else [])} for f in frames]
    np.savez_compressed(
        path,
        rgb=np.stack([f.rgb for f in frames]),
        depth=np.stack([f.depth for f in frames]),
        K=np.array(
            [
                [
                    f.intrinsics.width,
                    f.intrinsics.height,
                    f.intrinsics.fx,
                    f.intrinsics.fy,
                    f.intrinsics.cx,
                    f.intrinsics.cy,
                ]
                for f in frames
            ]
        ),
        T=np.stack([f.T_world_cam for f in frames]),
        ids=np.stack([f.segmentation.ids if f.segmentation else np.full(f.depth.shape, -1, np.int32) for f in frames]),
        meta=np.array(
            json.dumps(
                {
                    "labels": labels,
                    "frame_ids": [f.frame_id for f in frames],
                    "cameras": [f.camera for f in frames],
                    "stamps": [f.stamp for f in frames],
                }
            )
        ),
    )


def load_frames(path) -> list[RGBDFrame]:  # type: ignore[no-untyped-def]
    """Inverse of `save_frames`; a missing or malformed file is a clear ValueError."""
    import json
    from pathlib import Path

    import numpy as np

    from drivers.camera import CameraIntrinsics, Segmentation

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such frames file")
    try:
        with np.load(path, allow_pickle=False) as z:
            rgb, depth, K, T, ids = z["rgb"], z["depth"], z["K"], z["T"], z["ids"]
            meta = json.loads(str(z["meta"]))
    except (KeyError, OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a frames file written by save_frames ({exc})") from exc
    out = []
    for i in range(len(rgb)):
        w, h, fx, fy, cx, cy = K[i]
        labels = {int(k): (v[0], v[1]) for k, v in meta["labels"][i].items()}
        out.append(
            RGBDFrame(
                rgb[i],
                depth[i],
                CameraIntrinsics(int(w), int(h), float(fx), float(fy), float(cx), float(cy)),
                T[i].astype(np.float64),
                float(meta["stamps"][i]),
                meta["frame_ids"][i],
                meta["cameras"][i],
                Segmentation(ids[i].astype(np.int32), labels),
            )
        )
    return out
