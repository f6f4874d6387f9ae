"""The point map every backend produces and the backend interface.

A backend (projection voxels, the GeFF field decoded to points) turns frames into a `PointMap`:
points in `map` with features in the teacher's (= text encoder's) space. Queries, clustering,
the grid and geometry (`perception.service`) work on the point map only, so they are shared by
all backends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from drivers.camera import RGBDFrame
from perception.teachers import TeacherFeatures


@dataclass(frozen=True)
class PointMap:
    """A snapshot of a backend's map.

    points: (N, 3) float32/64, m in `map`. features: (N, D) float16/32, not necessarily unit
    length (consumers normalise). resolution: (N,) float32, the size (m) each point stands for
    (voxel edge; finer for wrist views). version: changes whenever the map changes (it only
    grows, also across a reset). The arrays
    may be views into the backend's storage: valid until the next `integrate`/`reset`.
    """

    points: NDArray[np.floating]
    features: NDArray[np.floating]
    resolution: NDArray[np.float32]
    version: int
    stamp: float = 0.0
    unit_features: bool = False  # rows already L2-normalised (consumers may skip norms)
    changed: NDArray[np.int64] | None = None
    """(N,) the map version at which each row last changed (its feature, or the point that
    occupies it); rows not newer than version v are what they were at v. None: unknown (a
    consumer's per-row cache must then be rebuilt whenever `version` changes)."""
    last_seen: NDArray[np.float64] | None = None
    """(N,) the stamp (s) of the latest frame that observed each row; None: not kept."""

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def dim(self) -> int:
        return int(self.features.shape[1])

    @classmethod
    def empty(cls, dim: int, version: int = 0) -> "PointMap":
        return cls(np.zeros((0, 3), np.float32), np.zeros((0, dim), np.float32), np.zeros(0, np.float32), version)


class MapBackend(Protocol):
    """Turns validated posed frames (and their teacher features) into a `PointMap`.

    The service validates frames before `integrate`, holds a lock around every call, and computes
    the teacher features once per frame (a backend may ignore them, e.g. a field that embeds the
    image itself, but GeFF uses them as its auxiliary input).
    """

    name: str

    def integrate(self, frame: RGBDFrame, teacher: TeacherFeatures) -> None: ...

    def point_map(self) -> PointMap: ...

    def reset(self) -> None: ...

    def memory_bytes(self) -> int:
        """Bytes held by the map (for the bench and for bounding memory)."""
        ...


@runtime_checkable
class ForgettingBackend(MapBackend, Protocol):
    """A backend whose point map carries `last_seen` and whose rows can be dropped: the
    service forgets what moves (people) once no view has seen it for a while."""

    def forget(self, rows: NDArray[np.int64]) -> None:
        """Drop these rows of the current point map (the map's version changes)."""
        ...
