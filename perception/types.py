"""The perception service's data types and protocol, shared by every backend and by clients.

World frame is `map`; all positions in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from drivers.camera import RGBDFrame


class PerceptionError(Exception):
    """Bad input to, or failure of, the perception service. The message says what and where."""


class PerceptionUnavailable(PerceptionError):
    """The (remote) service did not answer in time or is down."""


@dataclass(frozen=True)
class QueryResult:
    """Per-point relevance for a text query: `points` (N, 3) m, `scores` (N,) in [0, 1]."""

    points: NDArray[np.float64]
    scores: NDArray[np.float64]


@dataclass(frozen=True)
class Cluster:
    """A DBSCAN cluster of high-response points.

    centroid: (3,) m. extent: (3,) axis-aligned size, m. lower/upper: axis-aligned bounds.
    score: mean query score of the member points. points: (N, 3) member points.
    """

    centroid: NDArray[np.float64]
    extent: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    n_points: int
    score: float
    label: str
    points: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True)
class SemanticGrid:
    """2D grid over the `map` xy plane.

    Cell (i, j) covers x in [origin_x + j*res, origin_x + (j+1)*res), y likewise with i.
    occupancy: H x W bool (points between floor + clearance and robot height).
    known: H x W bool (cell observed at all). features: H x W x D float32 mean point features
    (zeros where unknown). cost: H x W float32 traversal cost >= 0, `np.inf` = lethal
    (occupancy inflated plus semantic affordances).
    """

    origin_x: float
    origin_y: float
    resolution: float
    occupancy: NDArray[np.bool_]
    known: NDArray[np.bool_]
    features: NDArray[np.float32]
    cost: NDArray[np.float32]
    stamp: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupancy.shape  # type: ignore[return-value]

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row i, column j) of the cell holding world point (x, y); may be out of bounds."""
        return int(np.floor((y - self.origin_y) / self.resolution)), int(
            np.floor((x - self.origin_x) / self.resolution)
        )

    def center_of(self, i: int, j: int) -> tuple[float, float]:
        """World (x, y) of the centre of cell (i, j)."""
        return (
            self.origin_x + (j + 0.5) * self.resolution,
            self.origin_y + (i + 0.5) * self.resolution,
        )


class PerceptionService(Protocol):
    """One protocol, served in-process or over Zenoh with the same calls."""

    def integrate(self, frame: RGBDFrame) -> None:
        """Add one posed RGB-D frame (head or wrist) to the map, incrementally."""
        ...

    def query(self, positives: Sequence[str], negatives: Sequence[str] | None = None) -> QueryResult:
        """Cosine similarity to each text, softmax with temperature over positives and
        negatives, summed probability of the positives, per map point."""
        ...

    def locate(
        self,
        text: str,
        negatives: Sequence[str] | None = None,
        eps: float | None = None,
        min_samples: int | None = None,
    ) -> list[Cluster]:
        """`query` then DBSCAN over high-response points: clusters, best first."""
        ...

    def query_part(
        self,
        cluster: Cluster,
        part: str,
        negatives: Sequence[str] | None = None,
        eps: float = 0.01,
        min_samples: int | None = None,
    ) -> list[Cluster]:
        """Conditional part query restricted to `cluster`'s points (LERF-TOGO style)."""
        ...

    def grid(self, affordances: Mapping[str, float] | None = None) -> SemanticGrid:
        """The 2D grid; `affordances` maps text to an extra cost (`inf` = lethal)."""
        ...

    def distance(self, points: NDArray[np.float64], max_distance: float | None = None) -> NDArray[np.float64]:
        """Distance (m) from each (N, 3) query point to the nearest occupied map point;
        with `max_distance`, distances at or beyond it may come back as inf (faster)."""
        ...

    def reset(self) -> None:
        """Forget the map."""
        ...
