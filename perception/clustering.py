"""High-response points to object hypotheses: DBSCAN (scikit-learn) over thresholded scores."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from sklearn.cluster import DBSCAN

from perception.types import Cluster


def cluster_points(
    points: NDArray[np.floating],
    scores: NDArray[np.floating],
    label: str,
    eps: float,
    min_samples: int,
    selected: NDArray[np.bool_],
    max_points: int = 20000,
) -> list[Cluster]:
    """DBSCAN over `points[selected]` -> clusters, best first.

    At most `max_points` points go in (the highest scores), which bounds DBSCAN's time on a
    broad query such as "floor". Order: score mass (mean score x points), descending: a large
    confident cluster beats a few stray points that happen to score high.
    """
    idx = np.nonzero(selected)[0]
    if len(idx) > max_points:
        idx = idx[np.argsort(-scores[idx], kind="stable")[:max_points]]
    if len(idx) < min_samples:
        return []
    pts = np.asarray(points[idx], dtype=np.float64)
    labels = DBSCAN(eps=eps, min_samples=min_samples).fit_predict(pts)
    clusters = []
    for k in range(int(labels.max()) + 1 if len(labels) else 0):
        member = labels == k
        p = pts[member]
        lower, upper = p.min(axis=0), p.max(axis=0)
        clusters.append(
            Cluster(
                centroid=p.mean(axis=0),
                extent=upper - lower,
                lower=lower,
                upper=upper,
                n_points=int(member.sum()),
                score=float(np.mean(scores[idx][member])),
                label=label,
                points=p,
            )
        )
    clusters.sort(key=lambda c: (-c.score * c.n_points, -c.score))
    return clusters
