"""High-response points to object hypotheses: DBSCAN (scikit-learn) over thresholded scores.

scikit-learn is imported on first use, not with this module: its import takes 3-8 s on a
loaded 2-core machine, and a mission's first locate comes seconds of simulated time after its
first tick. `prefetch()` starts that import in a background thread.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from perception.types import Cluster

_prefetch_lock = threading.Lock()
_prefetching: threading.Thread | None = None


def _import_dbscan() -> Any:
    from sklearn.cluster import DBSCAN

    return DBSCAN


def _prefetch_quietly() -> None:
    try:
        _import_dbscan()
    except ImportError:  # e.g. racing another thread's import: the first use imports it again
        pass


def prefetch() -> None:
    """Import scikit-learn's DBSCAN in a daemon thread (once per process)."""
    global _prefetching
    with _prefetch_lock:
        if _prefetching is None:
            _prefetching = threading.Thread(target=_prefetch_quietly, name="sklearn-import", daemon=True)
            _prefetching.start()


def cluster_points(
    points: NDArray[np.floating],
    scores: NDArray[np.floating],
    label: str,
    eps: float,
    min_samples: int,
    selected: NDArray[np.bool_],
    max_points: int = 20000,
    weights: NDArray[np.floating] | None = None,
) -> list[Cluster]:
    """DBSCAN over `points[selected]` -> clusters, best first.

    At most `max_points` points go into DBSCAN (an even subsample; the rest join their nearest
    clustered neighbour), which bounds its time on a broad query such as "floor". The centroid
    is the `weights`-weighted mean (the service passes each point's area, resolution², so the
    dense fine voxels of a wrist close-up do not drag a receptacle's centre to where the
    wrist looked). Order, best first: size (the summed `weights`, i.e. area, or the point
    count) times mean score to the 4th power: a large confident cluster beats a few stray
    points that happen to score high, and a clearly better match (0.99 against 0.66) beats a
    larger but weaker one (a "kitchen counter" answering "kitchen island").
    """
    idx = np.nonzero(selected)[0]
    if len(idx) < min_samples:
        return []
    DBSCAN = _import_dbscan()
    pts_all = np.asarray(points[idx], dtype=np.float64)
    if len(idx) > max_points:
        # DBSCAN on an even subsample (keeps the spatial spread, unlike keeping the top scores),
        # then every other point joins the cluster of its nearest clustered neighbour within eps.
        step = int(np.ceil(len(idx) / max_points))
        sample = np.arange(0, len(idx), step)
        sample_labels = DBSCAN(eps=eps, min_samples=max(1, min_samples // step)).fit_predict(pts_all[sample])
        labels = np.full(len(idx), -1, dtype=np.int64)
        labels[sample] = sample_labels
        clustered = sample[sample_labels >= 0]
        if len(clustered):
            rest = np.setdiff1d(np.arange(len(idx)), sample)
            d, nearest = cKDTree(pts_all[clustered]).query(pts_all[rest], k=1, distance_upper_bound=eps)
            ok = np.isfinite(d)
            labels[rest[ok]] = labels[clustered[nearest[ok]]]
    else:
        labels = DBSCAN(eps=eps, min_samples=min_samples).fit_predict(pts_all)
    pts = pts_all
    w = None if weights is None else np.asarray(weights, dtype=np.float64)[idx]
    clusters = []
    masses: dict[int, float] = {}
    for k in range(int(labels.max()) + 1 if len(labels) else 0):
        member = labels == k
        p = pts[member]
        lower, upper = p.min(axis=0), p.max(axis=0)
        clusters.append(
            Cluster(
                centroid=np.average(p, axis=0, weights=None if w is None else w[member]),
                extent=upper - lower,
                lower=lower,
                upper=upper,
                n_points=int(member.sum()),
                score=float(np.mean(scores[idx][member])),
                label=label,
                points=p,
            )
        )
        masses[id(clusters[-1])] = float(member.sum() if w is None else w[member].sum())
    clusters.sort(key=lambda c: -(c.score**4) * masses[id(c)])
    return clusters
