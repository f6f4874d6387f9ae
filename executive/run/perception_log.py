"""A perception service wrapper that writes one run-log event per call.

It forwards every call of the `PerceptionService` protocol unchanged and logs what was asked
and a short, deterministic summary of the answer (no wall-clock durations: the log must be the
same on every run of one seed). Attribute access it does not know is forwarded too (`ping`,
backend-specific extras), so skills cannot tell it is there.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np


def _cluster_summary(cluster: Any) -> dict[str, Any]:
    return {
        "label": getattr(cluster, "label", ""),
        "centroid": np.asarray(cluster.centroid).tolist(),
        "score": float(cluster.score),
        "n_points": int(cluster.n_points),
    }


class LoggedPerception:
    """`PerceptionService` that logs; `calls` counts calls by method."""

    def __init__(self, service: Any, log: Callable[[str, Mapping[str, Any]], None]) -> None:
        self._service = service
        self._log = log
        self.calls: dict[str, int] = {}

    @property
    def inner(self) -> Any:
        return self._service

    def _record(self, method: str, **fields: Any) -> None:
        self.calls[method] = self.calls.get(method, 0) + 1
        self._log("perception", {"call": method, **fields})

    def integrate(self, frame: Any) -> None:
        self._service.integrate(frame)
        self._record(
            "integrate",
            camera=getattr(frame, "camera", None) or getattr(frame, "name", None),
            stamp=getattr(frame, "stamp", None),
        )

    def query(self, positives: Sequence[str], negatives: Sequence[str] | None = None) -> Any:
        result = self._service.query(positives, negatives)
        scores = np.asarray(result.scores)
        self._record(
            "query",
            positives=list(positives),
            negatives=list(negatives or []),
            points=int(scores.size),
            max_score=float(scores.max()) if scores.size else 0.0,
        )
        return result

    def locate(
        self,
        text: str,
        negatives: Sequence[str] | None = None,
        eps: float | None = None,
        min_samples: int | None = None,
    ) -> Any:
        clusters = self._service.locate(text, negatives, eps=eps, min_samples=min_samples)
        self._record(
            "locate",
            text=text,
            negatives=list(negatives or []),
            clusters=[_cluster_summary(c) for c in clusters[:3]],
            n_clusters=len(clusters),
        )
        return clusters

    def query_part(
        self,
        cluster: Any,
        part: str,
        negatives: Sequence[str] | None = None,
        eps: float = 0.01,
        min_samples: int | None = None,
    ) -> Any:
        parts = self._service.query_part(cluster, part, negatives, eps=eps, min_samples=min_samples)
        self._record(
            "query_part",
            part=part,
            object=_cluster_summary(cluster),
            clusters=[_cluster_summary(c) for c in parts[:3]],
            n_clusters=len(parts),
        )
        return parts

    def grid(self, affordances: Mapping[str, float] | None = None) -> Any:
        grid = self._service.grid(affordances)
        self._record(
            "grid",
            affordances={k: float(v) for k, v in (affordances or {}).items()},
            shape=list(grid.shape),
            known=int(np.count_nonzero(grid.known)),
        )
        return grid

    def distance(self, points: Any, max_distance: float | None = None) -> Any:
        # Collision checks run thousands of times per plan: counted, not logged one by one.
        self.calls["distance"] = self.calls.get("distance", 0) + 1
        if max_distance is None:
            return self._service.distance(points)
        return self._service.distance(points, max_distance=max_distance)

    def reset(self) -> None:
        self._service.reset()
        self._record("reset")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._service, name)
