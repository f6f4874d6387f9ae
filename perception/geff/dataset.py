"""Turn posed frame sequences into training tensors (teacher features computed once per frame)."""

from __future__ import annotations

from typing import Iterable, Sequence

from drivers.camera import RGBDFrame
from perception.geff.config import GeffConfig
from perception.geff.encoder import FrameTensors, prepare_frame
from perception.geff import synthetic
from perception.teachers import Teacher


def prepare_sequences(sequences: Iterable[Sequence[RGBDFrame]], teacher: Teacher | None,
                      config: GeffConfig) -> list[list[FrameTensors]]:
    """Each frame at the working resolution, with the teacher's features (None without teacher)."""
    out = []
    for seq in sequences:
        out.append([prepare_frame(f, config, None if teacher is None else teacher.features(f).features) for f in seq])
    return out


def synthetic_frame_sequences(n_sequences: int, frames_per_sequence: int, seed: int,
                              width: int = 160, height: int = 120) -> list[list[RGBDFrame]]:
    """Orbit sequences through random analytic rooms (`perception.geff.synthetic`)."""
    from drivers.camera import CameraIntrinsics

    intr = CameraIntrinsics.from_hfov(width, height, 87.0)
    return [synthetic.orbit_sequence(synthetic.random_scene(seed * 1000 + i), frames_per_sequence,
                                     seed * 1000 + i, intr) for i in range(n_sequences)]
